"""The limits of a scenario as ``slidingmodes describe`` lists them (issue 11)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover - types only
    from rich.console import Console

    from ..experiment.scenario import Scenario


def limits_table(sc: Scenario, con: Console) -> None:
    """Print the scenario's limits (built for its defaults: URDF bounds resolved), if any."""
    from rich.markup import escape
    from rich.table import Table

    from ..experiment.build_limits import describe_limits
    from ..experiment.built import BuiltRun
    from ..experiment.files import ExperimentScenario

    if not isinstance(sc, ExperimentScenario):
        return
    exp = sc.experiment(sc.Params())
    if exp.limits is None or not exp.limits.enabled:
        return
    built = sc.build()
    if not isinstance(built, BuiltRun):
        return
    rows = describe_limits(built.controller)
    table = Table(title="limits (manifolds on top of the hierarchy; defaults from the URDF)")
    for col in ("limit", "kind", "bound", "reaching law"):
        table.add_column(col, overflow="fold")
    for r in rows:
        table.add_row(*(escape(r[k]) for k in ("name", "kind", "bound", "law")))
    con.print(table)
