"""A plain flocking controller: the paper's pipeline without pairing, as a baseline for studies.

Each robot aligns with its neighbours (eq. 10), keeps its distance (eq. 11-12) and, when it senses it,
follows the stimulus (eq. 14); it never picks a leader, so d_i = 0 in eq. 9. It takes the same presets as the
paper's controller (their `pairing` table is not used) and runs wherever that one runs:

    swarmsplit run --controller flocking --preset calibrated
"""

from __future__ import annotations

from swarmsplit.agents.config import ControllerConfig
from swarmsplit.agents.controller import PairingController
from swarmsplit.agents.perception import Seen


class NoLeader:
    """The pairing policy that never pairs."""

    leader: int | None = None

    def reset(self) -> None:
        pass

    def choose(self, seen: list[Seen], *, t: float, sensing: bool) -> int | None:
        return None


class FlockingController(PairingController):
    """Flocking without pairing: the paper's pipeline with a pairing policy that never picks a leader."""

    def __init__(self, robot_id: int, config: ControllerConfig) -> None:
        super().__init__(robot_id, config)
        self.pairing = NoLeader()
