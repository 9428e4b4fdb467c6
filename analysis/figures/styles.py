"""The one look of each controller variant and each set, shared by every figure and the animation.

:func:`variant_style` gives a controller variant (a result folder's name: ``rmpct``,
``rmpc``, ``ctc``, ``ctc-nff``, ``rmpct-dc``, or any other) its colour and line style. The
style depends on the name alone, never on which other variants a run or a campaign has or
in which order: RMPC-T+DC is the same purple in every figure of every run. The shipped
variants have fixed styles (:data:`VARIANT_STYLES`); another name gets one of
:data:`OTHER_STYLES`, chosen by a hash of the name (stable across processes and runs).

:data:`SET_STYLES` are the colours and line styles of the design's sets (X, X̄, Φ_K, Ω, U, Ū).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

__all__ = ["OTHER_STYLES", "SET_STYLES", "VARIANT_STYLES", "VariantStyle", "variant_style"]


@dataclass(frozen=True)
class VariantStyle:
    """How a variant's lines are drawn.

    Parameters
    ----------
    color : str
        A matplotlib colour.
    linestyle : str or tuple
        A matplotlib line style (``"-"``, ``"--"``, ``"-."``, ``":"`` or a dash tuple).
    """

    color: str
    linestyle: Any

    def line(self, **extra: Any) -> dict[str, Any]:
        """Keyword arguments of ``Axes.plot`` for this style (``extra`` added, and winning).

        Parameters
        ----------
        **extra
            Further keyword arguments (``lw``, ``label``, ...).

        Returns
        -------
        dict
            ``color``, ``linestyle`` and ``extra``.
        """
        return {"color": self.color, "linestyle": self.linestyle, **extra}


#: The shipped variants' styles: colour-blind-safe tab colours, one line style each.
VARIANT_STYLES: dict[str, VariantStyle] = {
    "rmpct": VariantStyle("tab:blue", "-"),
    "rmpc": VariantStyle("tab:orange", "--"),
    "ctc": VariantStyle("tab:green", "-."),
    "ctc-nff": VariantStyle("tab:red", (0, (1, 1.2))),
    "rmpct-dc": VariantStyle("tab:purple", (0, (5, 1.5, 1, 1.5, 1, 1.5))),
}
#: The styles of other variant names (by :func:`variant_style`'s hash of the name).
OTHER_STYLES: tuple[VariantStyle, ...] = (
    VariantStyle("tab:brown", "-"), VariantStyle("tab:pink", "--"), VariantStyle("tab:cyan", "-."),
    VariantStyle("tab:olive", (0, (1, 1.2))), VariantStyle("tab:gray", (0, (5, 1.5, 1, 1.5))),
)
#: Colour and line style of each set of the design, by its name in ``design.json``
#: (``Omega2``: the second section of Ω in the set figure).
SET_STYLES: dict[str, tuple[str, str]] = {
    "X": ("black", "-"), "Xbar": ("tab:gray", "--"), "Phi": ("tab:purple", "-"), "Omega": ("tab:green", "-"),
    "Omega2": ("tab:olive", ":"), "U": ("black", "-"), "Ubar": ("tab:red", "--"),
}


def variant_style(name: str) -> VariantStyle:
    """The style of the variant ``name``: the same object for the same name, whatever else is drawn.

    Parameters
    ----------
    name : str
        The variant (result folder) name; a name with a note in parentheses after it (a
        campaign's ``"rmpct (worst: sample 3)"``) is the variant's.

    Returns
    -------
    VariantStyle
        From :data:`VARIANT_STYLES`, else from :data:`OTHER_STYLES` by the CRC-32 of the name.
    """
    name = name.split(" (", 1)[0]
    fixed = VARIANT_STYLES.get(name)
    return fixed if fixed is not None else OTHER_STYLES[zlib.crc32(name.encode()) % len(OTHER_STYLES)]
