"""Exceptions raised on bad user input. Each message names the problem and the fix."""


class FTMASError(ValueError):
    """Base class of every input error raised by ftmas_env."""


class ModelError(FTMASError):
    """An agent or leader model violates a shape check or the paper's Assumption 1."""


class TopologyError(FTMASError):
    """A graph violates the paper's Assumption 2 (undirected, non-negative, leader-reachable)."""


class ScenarioError(FTMASError):
    """An unknown scenario id, an invalid override or an inconsistent scenario definition."""


class ActionError(FTMASError):
    """An action with the wrong keys, shape, dtype or a non-finite value."""


class DesignInfeasibleError(FTMASError):
    """An LMI of the control design is infeasible or its solution fails verification."""
