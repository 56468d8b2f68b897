"""The compiled core of the package; use the wrappers in ``shhs`` instead."""

from typing import Any, Callable, Dict, List, Optional, Tuple

class CompiledModel:
    name: str
    file: str
    parameters: List[Dict[str, Any]]
    states: List[Dict[str, str]]
    outputs: List[Dict[str, str]]
    def equations(self) -> str: ...
    def graph(self) -> str: ...
    def simulate(
        self,
        cycle: Optional[str] = ...,
        t_end: Optional[str] = ...,
        every: Optional[str] = ...,
        method: Optional[str] = ...,
        rtol: float = ...,
        atol: float = ...,
        audit: bool = ...,
        set: Optional[List[Tuple[str, str]]] = ...,
    ) -> Dict[str, Any]: ...
    def sweep(
        self,
        words: Dict[str, Any],
        output: str,
        method: str,
        resume: bool,
        shard: Optional[str],
        threads: Optional[int],
        progress: Optional[Callable[[int, int], Any]] = ...,
        verify: int = ...,
    ) -> Tuple[str, List[Dict[str, Any]]]: ...
    def optimize(
        self,
        words: Dict[str, Any],
        method: str,
        max_evals: int,
        starts: int,
        history: str,
        plot: Optional[str],
        progress: Optional[Callable[[Dict[str, Any]], Any]] = ...,
        compare_with: List[str] = ...,
    ) -> Tuple[str, str]: ...

def load(
    path: str,
    params: Optional[str] = ...,
    set: Optional[List[str]] = ...,
    quasi_static: Optional[List[str]] = ...,
    backward: bool = ...,
) -> CompiledModel: ...
