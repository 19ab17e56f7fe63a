"""gpomcp: POMCP planning over a Gaussian-process belief, for online adaptive sampling.

The engine is Rust (``gpomcp._gpomcp``); this package re-exports it:

- ``run(config, seeds=range(5), backend=None)``: whole episodes, as ``gpomcp run``
  (one summary dict per seed, the numbers of the CLI's summary.json);
- ``sweep(config, out)``: a sweep file over any config keys, as ``gpomcp sweep`` (the same
  crash-safe, resumable ``results.jsonl``; one dict per finished episode);
- ``Planner(config)``: live planning, ``.plan()`` / ``.observe(position, value)`` /
  ``.belief(positions)``;
- ``Field.from_array`` / ``Field.from_samples``: ground-truth fields from NumPy data;
- ``fit(X, y)``: GP hyperparameters by maximum marginal likelihood.

Bad input raises ``ValueError`` with the engine's message.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Iterable

from ._gpomcp import Field, Planner, fit, sweep
from ._gpomcp import run as _run

if TYPE_CHECKING:
    from ._gpomcp import Config

__all__ = ["Field", "Planner", "fit", "run", "sweep"]


def run(
    config: Config,
    seeds: Iterable[int] = range(5),
    backend: str | None = None,
    threads: int = 0,
    field: Field | None = None,
    records: bool = False,
) -> list[dict[str, Any]]:
    """Runs one episode per seed and returns each episode's summary as a dict.

    ``config`` is a path, TOML text or a dict with the TOML structure; ``field`` (a
    ``Field``) replaces the config's environment; ``records=True`` adds each episode's
    per-step rows (steps.csv) under ``"records"``. ``backend`` ("auto", "cpu" or
    "gpu") overrides the config's ``backend`` key, as ``--backend`` does; left out, the
    key (default "auto") decides. ``threads`` (0 = all cores) is bounded as ``--threads``.
    """
    return _run(config, [int(s) for s in seeds], backend, threads, field, records)
