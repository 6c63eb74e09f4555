"""Sequential Soft Option Critic: :class:`SSOCAgent` (``agent.py`` reads against the paper's Algorithms 1 and 2)
and its pieces: the selection rule (``selection``), the nested termination functions and the tests that stand in
for them (``termination``), the BCE refit (``refit``), the research extensions beyond the paper
(``extensions``), the checkpoint (``checkpoint``) and the option figures (``figures``)."""

from ssoc.agents.ssoc.agent import SSOCAgent
from ssoc.agents.ssoc.figures import FIGURE_LAYOUT_SEED, figure_env_kwargs, write_option_figures
from ssoc.agents.ssoc.option import Decision, Option
from ssoc.agents.ssoc.refit import (
    KNOWN_NEGATIVE,
    balanced_indices,
    bce_labels,
    labelled_buffer,
    segment_labels,
    termination_accuracy,
)
from ssoc.agents.ssoc.selection import OptionRun, nested_selection, select
from ssoc.agents.ssoc.termination import (
    LearnedTermination,
    OracleTermination,
    TerminationNet,
    TerminationTest,
    beta_td_target,
)

__all__ = [
    "FIGURE_LAYOUT_SEED",
    "KNOWN_NEGATIVE",
    "Decision",
    "LearnedTermination",
    "Option",
    "OptionRun",
    "OracleTermination",
    "SSOCAgent",
    "TerminationNet",
    "TerminationTest",
    "balanced_indices",
    "bce_labels",
    "beta_td_target",
    "figure_env_kwargs",
    "labelled_buffer",
    "nested_selection",
    "segment_labels",
    "select",
    "termination_accuracy",
    "write_option_figures",
]
