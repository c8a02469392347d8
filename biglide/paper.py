"""What the paper reports, in one place: Table 1 of Allouche et al. (2017), the ISV and IAE of
the TS-PDC and the CTC for three payloads over one period of the circle (T = 0.5 s).

The paper gives no units. ISV is presumably N^2*s (forces in N, as its ``|Gamma| <= 50 N``); the
IAE is read as um*s (docs/reproduction.md: in mm*s the CTC's 28.06 at 0 kg would be a mean
radial error of 56 mm over 0.5 s, more than the whole workspace, for a run the paper calls
"good tracking"; in um*s it is 56 um).
"""

from __future__ import annotations

from typing import Any

__all__ = ["TABLE1", "PAYLOADS", "CONTROLLERS", "IAE_UNIT_GUESS", "ISV_UNIT_GUESS", "table1_cell"]

#: The paper's payloads [kg]: none, 50 % and 100 % of the robot's global mass.
PAYLOADS = (0.0, 0.816, 1.632)
#: The two controllers of Table 1: "pdc" is the paper's "TS".
CONTROLLERS = ("pdc", "ctc")

#: Table 1 as printed (no units given).
TABLE1: dict[str, Any] = {
    "delta_m": list(PAYLOADS),
    "ISV": {"pdc": [50.05, 58.84, 277.33], "ctc": [55.2, 58.23, 446.6]},
    "IAE": {"pdc": [0.4287, 0.6281, 1.458], "ctc": [28.06, 253.7, 943.6]},
    "T": 0.5,
    "note": "units not given in the paper; ISV presumably N^2*s (forces in N, as its |Gamma| <= 50 N)",
}
#: Our reading of the paper's IAE unit: (unit, its value in SI: m*s).
IAE_UNIT_GUESS = ("um*s", 1e-6)
#: Our reading of the paper's ISV unit: (unit, its value in SI: N^2*s).
ISV_UNIT_GUESS = ("N^2*s", 1.0)


def table1_cell(controller: str, delta_m: float, duration: float) -> dict | None:
    """The paper's Table 1 entry of a run, if the run is one of the table's.

    Parameters
    ----------
    controller : str
        ``"pdc"`` or ``"ctc"``.
    delta_m : float
        The payload [kg].
    duration : float
        The run's length [s] (the table's runs last one period, 0.5 s).

    Returns
    -------
    dict or None
        ``{"IAE": ..., "ISV": ...}`` as printed (units :data:`IAE_UNIT_GUESS`,
        :data:`ISV_UNIT_GUESS`), or None when the run is not a cell of the table.
    """
    if controller not in CONTROLLERS or abs(duration - TABLE1["T"]) > 1e-9:
        return None
    for i, m in enumerate(PAYLOADS):
        if abs(delta_m - m) <= 1e-9:
            return {"IAE": TABLE1["IAE"][controller][i], "ISV": TABLE1["ISV"][controller][i]}
    return None
