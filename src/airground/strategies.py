"""The strategy families a scenario chooses from, each in one registry: the name a scenario file uses, the
integer code the compiled kernels compare against, and what it does (docs/design.md, "Strategies").

A kernel reads the chosen code from its parameter record (`c.spacing == EVEN`); the scenario validates a
name against `SPACING.names`; docs/scenario.md lists the same names. Adding a strategy is one entry here and
its branch in the law that dispatches on the family."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Strategy:
    name: str
    code: int
    doc: str


class Registry:
    """The strategies of one family, in a fixed order: code k is the k-th entry."""

    def __init__(self, family: str, *entries: tuple[str, str]):
        self.family = family
        self.entries = tuple(Strategy(name, code, doc) for code, (name, doc) in enumerate(entries))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.entries)

    def code(self, name: str) -> int:
        for s in self.entries:
            if s.name == name:
                return s.code
        raise ValueError(f"unknown {self.family} strategy {name!r}; allowed: {', '.join(self.names)}")

    def doc(self) -> str:
        """One line per strategy: name: what it does."""
        return "; ".join(f"{s.name!r}: {s.doc}" for s in self.entries)


SPACING = Registry(
    "spacing",
    ("paper", "the paper's eqs 1-3: the virtual leader and the two nearest neighbours"),
    ("even", "exact even spacing: every UGV steers to its slot of one even polygon on the circle"),
)
PAPER, EVEN = (SPACING.code(n) for n in ("paper", "even"))

AVOIDANCE = Registry(
    "avoidance",
    ("none", "no avoidance (the safety brake still acts)"),
    ("region", "the paper's collision prediction region, turning -90 degrees at a time"),
    ("region-nearest", "the same region, taking the smallest free turn away from the nearest blocker"),
    ("orca", "optimal reciprocal collision avoidance (velocity obstacles)"),
    ("cbf", "control barrier functions, an exact two-variable QP"),
)
NONE, REGION, REGION_NEAREST, ORCA, CBF = (AVOIDANCE.code(n) for n in AVOIDANCE.names)

FALLBACK = Registry(
    "parking fallback",
    ("double-tolerances", "double the parking tolerances"),
    ("restore-second-neighbour", "give the second neighbour back its effect near the target"),
)
DOUBLE_TOLERANCES, RESTORE_SECOND_NEIGHBOUR = (FALLBACK.code(n) for n in FALLBACK.names)

PAPER_PARKING = Registry(
    "paper parking",
    ("settled", "when the law has settled: on the circle with |v_coord| / k_lin below settle_tol for settle_s"),
    ("neighbours", "when both nearest neighbours are within neigh_tol of d_neigh (often never, for n >= 4)"),
)
SETTLED, NEIGHBOURS = (PAPER_PARKING.code(n) for n in PAPER_PARKING.names)
