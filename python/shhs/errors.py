"""The exceptions of the shhs package."""

from __future__ import annotations

from typing import Any, Dict, List, Optional


class ModelError(Exception):
    """The model (or a file it reads) has errors.

    ``str(e)`` is the rendered report, as ``shhs check`` prints it; ``diagnostics`` holds
    one dict per problem: ``code`` (``shhs::…``), ``message``, ``file``, ``line``,
    ``column`` (1-based; None where the problem has no place in a file) and ``help``.
    """

    def __init__(self, message: str, diagnostics: Optional[List[Dict[str, Any]]] = None):
        super().__init__(message)
        self.diagnostics: List[Dict[str, Any]] = list(diagnostics or [])


class SimulationError(Exception):
    """The integration failed numerically.

    ``time`` is when (s), ``state`` the state most to blame (its element's name and
    variable, such as ``mass.p``; None where no one state is), ``element`` the element
    it belongs to (``mass``; None for a model-level energy), and ``partial`` the
    :class:`shhs.Result` up to the failure.
    """

    def __init__(self, message: str, time: Optional[float] = None,
                 state: Optional[str] = None, partial: Any = None):
        super().__init__(message)
        self.time = time
        self.state = state
        self.element = state.rsplit(".", 1)[0] if state and "." in state else None
        self.partial = partial
