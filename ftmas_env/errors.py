"""Exceptions raised on bad user input. Each message names the field or argument and the fix."""

from __future__ import annotations

import difflib


class FTMASError(ValueError):
    """Base class of every input error raised by ftmas_env and the layers above it."""


class ModelError(FTMASError):
    """An agent or leader model violates a shape check or the paper's Assumption 1."""


class TopologyError(FTMASError):
    """A graph violates the paper's Assumption 2 (undirected, non-negative, leader-reachable) or, for a directed graph,
    has no spanning tree rooted at the leader."""


class ScenarioError(FTMASError):
    """An unknown scenario id, an invalid override or an inconsistent scenario definition."""


class ActionError(FTMASError):
    """An action with the wrong keys, shape, dtype or a non-finite value. Where one entry is at fault, ``env``
    and ``agent`` (indices) say whose action it is and ``reason`` what is wrong with it, so that each face
    names the agent in its own terms (``for_agent``)."""

    def __init__(self, message: str, *, env: int | None = None, agent: int | None = None, reason: str | None = None):
        super().__init__(message)
        self.env, self.agent, self.reason = env, agent, reason

    def for_agent(self, name) -> ActionError:
        """The same error with its agent called ``name(agent)`` ("action of NAME ..."); itself without an agent."""
        if self.agent is None:
            return self
        return ActionError(f"action of {name(self.agent)} {self.reason}", env=self.env, agent=self.agent,
                           reason=self.reason)


class OptionError(FTMASError):
    """An invalid argument of a call: reset options, seeds, policy parameters, command-line flags, configs."""


class DesignInfeasibleError(FTMASError):
    """An LMI of the control design is infeasible or its solution fails verification."""


def suggest(name: str, choices) -> str:
    """' (did you mean 'a' or 'b'?)' for the choices closest to ``name``, '' if none is close."""
    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=3, cutoff=0.5)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
