"""The contract every HAL driver follows: one lifecycle, one shutdown verb, a state snapshot.

Modelled on ROS 2 managed nodes (unconfigured -> inactive -> active, back with deactivate and
cleanup, finalized by shutdown) and on python-can's `BusABC` (an idempotent `shutdown()`, a
context manager, a `ResourceWarning` when an open bus is garbage-collected):

    configure()   unconfigured -> inactive   open the device, see it answer; no motion
    activate()    inactive -> active         start doing the job (e.g. arm the motors)
    deactivate()  active -> inactive         stop doing it, stay connected
    cleanup()     inactive -> unconfigured   close the device; configure() may follow (in place)
    shutdown()    any -> finalized           idempotent; from active it deactivates first

`async with driver:` configures and activates, and shuts down on exit. Drivers implement the
hooks `_on_configure`, `_on_activate`, `_on_deactivate`, `_on_cleanup`, `_on_shutdown`;
`component_state()` is the snapshot (name, lifecycle, health). A driver configured but never
shut down warns with a `ResourceWarning` when it is garbage-collected.
"""

from __future__ import annotations

import enum
import warnings
from dataclasses import dataclass
from typing import Any


class Lifecycle(enum.StrEnum):
    """A driver's lifecycle state (the values are what telemetry and logs carry)."""

    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


class LifecycleError(RuntimeError):
    """A transition that the current lifecycle state does not allow."""


@dataclass(frozen=True)
class ComponentState:
    """Snapshot of one driver: name, lifecycle, health (`hal.health.Health.snapshot()`)."""

    name: str
    lifecycle: Lifecycle
    health: dict[str, Any]


class Component:
    """Base of the HAL drivers (see the module docstring for the contract)."""

    _lifecycle: Lifecycle = Lifecycle.UNCONFIGURED
    component_name: str = "component"

    @property
    def lifecycle(self) -> Lifecycle:
        return self._lifecycle

    def _require_state(self, *allowed: Lifecycle, action: str) -> None:
        if self._lifecycle not in allowed:
            raise LifecycleError(
                f"{self.component_name}: {action} needs lifecycle {' or '.join(a.value for a in allowed)}, "
                f"it is {Lifecycle(self._lifecycle).value}"
            )

    async def configure(self) -> None:
        self._require_state(Lifecycle.UNCONFIGURED, action="configure()")
        await self._on_configure()
        self._lifecycle = Lifecycle.INACTIVE

    async def activate(self) -> None:
        self._require_state(Lifecycle.INACTIVE, action="activate()")
        await self._on_activate()
        self._lifecycle = Lifecycle.ACTIVE

    async def deactivate(self) -> None:
        self._require_state(Lifecycle.ACTIVE, action="deactivate()")
        self._lifecycle = Lifecycle.INACTIVE
        await self._on_deactivate()

    async def cleanup(self) -> None:
        self._require_state(Lifecycle.INACTIVE, action="cleanup()")
        await self._on_cleanup()
        self._lifecycle = Lifecycle.UNCONFIGURED

    async def shutdown(self) -> None:
        """Idempotent; allowed in every state."""
        if self._lifecycle == Lifecycle.FINALIZED:
            return
        was = Lifecycle(self._lifecycle)
        self._lifecycle = Lifecycle.FINALIZED
        await self._on_shutdown(was)

    # hooks: no-ops unless a driver has something to do
    async def _on_configure(self) -> None:
        return None

    async def _on_activate(self) -> None:
        return None

    async def _on_deactivate(self) -> None:
        return None

    async def _on_cleanup(self) -> None:
        return None

    async def _on_shutdown(self, was: Lifecycle) -> None:
        return None

    def component_state(self) -> ComponentState:
        health = getattr(self, "health", None)
        snap = health.snapshot() if health is not None and hasattr(health, "snapshot") else {}
        return ComponentState(self.component_name, Lifecycle(self._lifecycle), snap)

    async def __aenter__(self) -> Component:
        if self._lifecycle == Lifecycle.UNCONFIGURED:
            await self.configure()
        if self._lifecycle == Lifecycle.INACTIVE:
            await self.activate()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.shutdown()

    def __del__(self) -> None:
        if getattr(self, "_lifecycle", Lifecycle.UNCONFIGURED) in (Lifecycle.INACTIVE, Lifecycle.ACTIVE):
            warnings.warn(
                f"{self.component_name} was not shut down (lifecycle {Lifecycle(self._lifecycle).value}); "
                "call shutdown() or use 'async with'",
                ResourceWarning,
                stacklevel=2,
                source=self,
            )
