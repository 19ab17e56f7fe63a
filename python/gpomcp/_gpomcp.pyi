"""Type stubs of the Rust extension module (see python/src/lib.rs)."""

from os import PathLike
from typing import Any, Mapping, Sequence, Union

import numpy as np
import numpy.typing as npt

Config = Union[str, PathLike[str], Mapping[str, Any]]
"""A config file's path, TOML text (a str with ``=`` or a newline) or a dict."""

def run(
    config: Config,
    seeds: Sequence[int] | None = None,
    backend: str | None = None,
    threads: int = 0,
    field: Field | None = None,
    records: bool = False,
) -> list[dict[str, Any]]: ...
def sweep(
    config: Union[str, PathLike[str]],
    out: Union[str, PathLike[str]],
    resume: bool = False,
    shard: str | None = None,
    backend: str | None = None,
    threads: int = 0,
) -> list[dict[str, Any]]: ...
def fit(
    x: npt.ArrayLike, y: npt.ArrayLike, per_dimension: bool = False
) -> dict[str, Any]: ...

class Field:
    @staticmethod
    def from_array(
        values: npt.ArrayLike,
        cell_size: float,
        origin: Sequence[float] | None = None,
        interpolation: str = "auto",
        k: int = 10,
        gp: Mapping[str, Any] | None = None,
        grid_cell_size: float | None = None,
        cells: tuple[int, int, int] | None = None,
        start: tuple[int, int, int] | None = None,
    ) -> Field: ...
    @staticmethod
    def from_samples(
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        cell_size: float = 3.0,
        interpolation: str = "knn",
        k: int = 10,
        gp: Mapping[str, Any] | None = None,
        cells: tuple[int, int, int] | None = None,
        start: tuple[int, int, int] | None = None,
    ) -> Field: ...
    @staticmethod
    def from_config(config: Config) -> Field: ...
    @property
    def dims(self) -> list[int]: ...
    @property
    def origin(self) -> list[float]: ...
    @property
    def step(self) -> list[float]: ...
    @property
    def start(self) -> list[int]: ...
    def values(self) -> np.ndarray: ...

class Planner:
    def __init__(
        self, config: Config, seed: int | None = None, field: Field | None = None
    ) -> None: ...
    def plan(
        self, time_budget_ms: float | None = None, robot: int | None = None
    ) -> dict[str, Any]: ...
    def observe(
        self, position: Sequence[float], value: float, robot: int | None = None
    ) -> dict[str, Any]: ...
    def observe_cell(
        self, cell: tuple[int, int, int], value: float, robot: int | None = None
    ) -> dict[str, Any]: ...
    @property
    def robots(self) -> int: ...
    @property
    def start_cells(self) -> list[tuple[int, int, int]]: ...
    def belief(
        self, positions: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
    def reset(self, seed: int | None = None) -> None: ...
    def truth(self, position: Sequence[float]) -> float: ...
    def records(self) -> list[dict[str, Any]]: ...
    @property
    def start_position(self) -> list[float]: ...
    @property
    def grid(self) -> dict[str, Any]: ...
    @property
    def budget(self) -> int: ...
    @property
    def seed(self) -> int: ...
