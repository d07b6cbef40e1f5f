"""Which policies a mission flies: the UAV search policy, the USV route planner and the charging scheduler.

One record, :class:`PolicyChoice`, carries the three names under one name, ``policies``, from the command
line to the agents' brains (``docs/architecture.md``, "From --search to the agent"): ``--search``,
``--planner`` and ``--scheduler`` give it (``seasar.cli.args.policy_choice``), the mission holds it
(``MissionOptions.policies``), writes it into the log (``RunInfo.policies``, :meth:`PolicyChoice.as_dict`)
and onto each agent process's command line (:meth:`PolicyChoice.argv`), and an agent builds its brain from
it (``autonomy.agents.launch.make_node``).

Each field is one family: its flag is ``--<field>``, and its choices, its default and its help come from
the family's registry (:meth:`PolicyChoice.families`), so that adding a policy stays one registry line (or
one entry point of an installed package, a plugin: ``docs/plugins.md``) and a default is written once, in
its registry. A field may name a plugin's policy; the defaults are built-ins. Importing this module imports
the three registries and no policy code (no torch); their plugins are read from the installed metadata when
a name is first asked for.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from seasar.autonomy.charging import SCHEDULERS
from seasar.autonomy.plan import PLANNERS
from seasar.autonomy.registry import Registry
from seasar.autonomy.search import POLICIES


def _family(registry: Registry, what: str) -> Any:
    """A field of :class:`PolicyChoice`: its default is ``registry``'s, ``what`` its help."""
    return field(default=registry.default, metadata={"registry": registry, "help": what})


@dataclass(frozen=True)
class PolicyChoice:
    """A policy name per family (not checked here: a name no entry has fails where it is built, with
    ``UnknownName``; the command line refuses one before, by its choices)."""

    search: str = _family(POLICIES, "UAV search policy")
    planner: str = _family(PLANNERS, "USV route planner")
    scheduler: str = _family(SCHEDULERS, "USV charging scheduler")

    @classmethod
    def families(cls) -> tuple[tuple[str, Registry, str], ...]:
        """``(field, registry, help)`` per family, in the order of the fields (and of the flags)."""
        return tuple((f.name, f.metadata["registry"], f.metadata["help"]) for f in fields(cls))

    def as_dict(self) -> dict[str, str]:
        """``{"search": name, "planner": name, "scheduler": name}``: the log's ``seasar.policies``."""
        return {name: getattr(self, name) for name, _, _ in self.families()}

    def argv(self) -> list[str]:
        """``["--search", name, "--planner", name, "--scheduler", name]``: the choice on a command line."""
        return [a for name, value in self.as_dict().items() for a in (f"--{name}", value)]
