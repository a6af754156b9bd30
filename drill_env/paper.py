"""The paper's controller cases in one place (Monteiro & Trindade 2017, Table 3 and section 4.3).

:data:`PAPER_CASES` lists every case for which the paper gives gains and a deviation index J:

* Table 3 -- optimal PI gains at constant WOB (100, 120, 140, 160 kN, omega_ref = 100 rpm);
* section 4.3 -- PI with dynamic WOB, eq. (4), at 120, 140 and 160 kN (Figures 13-15).

:data:`PAPER_KW_KNS` is the paper's list of dynamic-WOB gains K_w per target WOB (section 4.3:
"{1, 1.2, 1.4, 1.7 and 2} kNs for the target WOB of {80, 100, 120, 140 and 160} kN"); for 80 and 100 kN the
paper reports no J with dynamic WOB (and for 80 kN no PI gains at all).

J is a fraction (0.099, not 9.9 %). The 160 kN PI case is 35.4 % in Table 3 and "35.8 %" in the text of
section 4.3; Table 3 is used.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperCase:
    """One controller case of the paper (omega_ref = 100 rpm, 100 s from free rotation at 70 rpm)."""

    wob_kn: float  #: target WOB, kN
    kp: float  #: K_p, N m s
    ki: float  #: K_i, N m
    kw_kns: float  #: K_w of eq. (4), kN s/rad (0 = constant WOB)
    J_paper: float  #: deviation index of eq. (5) reported by the paper, a fraction
    label: str  #: where the paper reports it

    @property
    def policy(self) -> str:
        """``"pi"`` (constant WOB) or ``"dynwob"`` (dynamic WOB, eq. 4)."""
        return "dynwob" if self.kw_kns > 0.0 else "pi"

    @property
    def rpm(self) -> float:
        return 100.0


PAPER_CASES: tuple[PaperCase, ...] = (
    PaperCase(100.0, 675.0, 125.0, 0.0, 0.058, "Table 3, 100 kN"),
    PaperCase(120.0, 675.0, 175.0, 0.0, 0.099, "Table 3, 120 kN"),
    PaperCase(140.0, 650.0, 150.0, 0.0, 0.150, "Table 3, 140 kN"),
    PaperCase(160.0, 512.0, 63.0, 0.0, 0.354, "Table 3, 160 kN"),
    PaperCase(120.0, 675.0, 175.0, 1.4, 0.082, "Sec. 4.3 / Fig. 13, 120 kN, Kw 1.4"),
    PaperCase(140.0, 600.0, 200.0, 1.7, 0.133, "Sec. 4.3 / Fig. 14, 140 kN, Kw 1.7"),
    PaperCase(160.0, 550.0, 175.0, 2.0, 0.256, "Sec. 4.3 / Fig. 15, 160 kN, Kw 2.0"),
)

#: Table 3's target WOBs (kN): the four paper WOBs every comparison table reports.
TABLE3_WOBS_KN: tuple[float, ...] = tuple(c.wob_kn for c in PAPER_CASES if c.kw_kns == 0.0)

#: Section 4.3: the dynamic-WOB gain K_w (kN s/rad) chosen for each target WOB (kN).
PAPER_KW_KNS: dict[float, float] = {80.0: 1.0, 100.0: 1.2, 120.0: 1.4, 140.0: 1.7, 160.0: 2.0}

__all__ = ["PaperCase", "PAPER_CASES", "PAPER_KW_KNS", "TABLE3_WOBS_KN"]
