"""DME-DRL (He et al., ICPADS 2020), the paper's learned baseline, as an exploration method (``dme_drl``).

A trained direction policy (``model=dme_drl``: a CNN over the robot's map with an LSTM and one
logit per direction sector) runs like ``tbde_net``: each robot's own view, in turn with the
goals teammates in contact just chose, the masked argmax at test time. The chosen sector's
nearest frontier target (`tbde.world.sectors`) is the robot's goal.
"""

from __future__ import annotations

import pathlib

from tbde.methods.tbde_net import PolicyMethod

#: The DME-DRL checkpoint shipped with the package (the paper's world, any team size; docs/results.md).
SHIPPED_DME_DRL = pathlib.Path(__file__).resolve().parents[1] / "checkpoints" / "dme_drl_paper.pt"


class DMEDRLMethod(PolicyMethod):
    """``DMEDRLMethod(checkpoint=path)``: a ``model=dme_drl`` checkpoint (None: the shipped one)."""

    name = "dme_drl"
    shipped = SHIPPED_DME_DRL
    action_heads = ("directions",)
