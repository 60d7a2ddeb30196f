"""Joint orders: the model's tree order vs the Go2 wire order (FR, FL, RR, RL).

The composite model's 19 actuated joints are, in tree order, the Go2 legs as the URDF
lists them (FL, FR, RL, RR; hip, thigh, calf each) followed by nero_joint1..7. The Go2
low-level protocol numbers its 12 leg motors FR, FL, RR, RL. :class:`JointOrder` is the one
mapping between the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_LEG_JOINTS = ("hip", "thigh", "calf")
#: Go2 motor slots 0..11 on the wire (unitree_go LowCmd_/LowState_ motor_cmd/motor_state).
GO2_WIRE_ORDER: tuple[str, ...] = tuple(
    f"{leg}_{j}_joint" for leg in ("FR", "FL", "RR", "RL") for j in _LEG_JOINTS
)
NERO_JOINTS: tuple[str, ...] = tuple(f"nero_joint{i}" for i in range(1, 8))


@dataclass(frozen=True)
class JointOrder:
    """actuated: the 19 actuated joint names in tree order (model order after root_joint)."""

    actuated: tuple[str, ...]

    def __post_init__(self) -> None:
        missing = [n for n in GO2_WIRE_ORDER + NERO_JOINTS if n not in self.actuated]
        if missing or len(self.actuated) != 19:
            raise ValueError(f"JointOrder: expected the 12 Go2 and 7 NERO joints, missing {missing}")

    @property
    def leg_tree(self) -> tuple[str, ...]:
        """The 12 leg joints in tree order."""
        return tuple(n for n in self.actuated if n in GO2_WIRE_ORDER)

    @property
    def wire_from_tree(self) -> np.ndarray:
        """(12,) int: wire slot k holds tree leg joint wire_from_tree[k]."""
        tree = self.leg_tree
        return np.array([tree.index(n) for n in GO2_WIRE_ORDER], dtype=int)

    @property
    def tree_from_wire(self) -> np.ndarray:
        """(12,) int: tree leg joint i sits in wire slot tree_from_wire[i]."""
        return np.argsort(self.wire_from_tree)

    @property
    def leg_indices(self) -> np.ndarray:
        """(12,) int: positions of the leg joints among the 19 actuated joints (tree order)."""
        return np.array([self.actuated.index(n) for n in self.leg_tree], dtype=int)

    @property
    def arm_indices(self) -> np.ndarray:
        """(7,) int: positions of nero_joint1..7 among the 19 actuated joints."""
        return np.array([self.actuated.index(n) for n in NERO_JOINTS], dtype=int)

    def legs_tree_to_wire(self, x_tree: np.ndarray) -> np.ndarray:
        """Leg quantity (12,) in tree order → (12,) in Go2 wire order."""
        x = np.asarray(x_tree)
        if x.shape[-1] != 12:
            raise ValueError(f"expected 12 leg values, got shape {x.shape}")
        return x[..., self.wire_from_tree]

    def legs_wire_to_tree(self, x_wire: np.ndarray) -> np.ndarray:
        """Leg quantity (12,) in Go2 wire order → (12,) in tree order."""
        x = np.asarray(x_wire)
        if x.shape[-1] != 12:
            raise ValueError(f"expected 12 leg values, got shape {x.shape}")
        return x[..., self.tree_from_wire]
