# SPDX-License-Identifier: Apache-2.0
"""The interface through which a viewer (or any tool) reads and changes an emitter's flow rate while running.

Emitters are built by the emitter builder (``load_usd(emitter_builder=...)``, :mod:`.usd_emitters` by default),
which returns one handle per emitter prim into ``scene.info["emitters"]``. A handle that also implements
:class:`RateControl` can have its rate changed live::

    class MyEmitter:
        name = "/World/Tap"           # what a panel shows
        rate = 1.0e-4                 # volume flow [m^3/s], read every frame

        def set_rate(self, rate: float) -> None:
            if not rate >= 0.0:       # refuse with ValueError naming the field
                raise ValueError(f"emitter rate must be >= 0 m^3/s; got {rate!r}")
            self.rate = rate

Handles that do not implement it are listed by :func:`emitter_rate_controls` as nothing, so a panel shows no
rate control for them.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable


@runtime_checkable
class RateControl(Protocol):
    """An emitter whose volume flow rate [m^3/s] can be read and set while the scene runs."""

    name: str
    """A label for the emitter (e.g. its USD prim path)."""

    @property
    def rate(self) -> float:
        """The current volume flow rate [m^3/s]."""
        ...

    def set_rate(self, rate: float) -> None:
        """Set the volume flow rate [m^3/s]; raise ``ValueError`` (naming the field) for a value it refuses."""
        ...


def emitter_rate_controls(scene) -> list[RateControl]:
    """The emitters of ``scene`` (``scene.info["emitters"]`` and the stepper's) whose rate can be changed live."""
    handles = list(getattr(scene, "info", {}).get("emitters", []) or [])
    stepper = getattr(scene, "stepper", None)
    for e in getattr(stepper, "emitters", []) or []:
        if not any(e is h for h in handles):
            handles.append(e)
    return [h for h in handles if isinstance(h, RateControl)]
