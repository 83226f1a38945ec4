# SPDX-License-Identifier: Apache-2.0
"""Check a USD file as ``usdchecker`` does.

usd-core 26 ships no ``usdchecker`` executable, and its ``UsdUtils.ComplianceChecker`` is gone: since
OpenUSD 25 ``usdchecker`` runs the validators of the ``UsdValidation`` framework. :func:`check_usd` runs all
of them that the installed USD registers (stage metadata, composition, attribute types, UsdGeom, UsdShade,
UsdSkel, UsdPhysics: colliders, rigid bodies, joints, articulations; package rules), on a stage opened as
:func:`~sphere_newton.scene.usd_reader.open_stage` opens it (asset paths such as
``@newton/examples/assets/bunny.usd@`` resolve inside the installed Newton; for that :func:`check_usd` adds the
Newton search path to the default resolver's search path of the process).
"""

from __future__ import annotations

import os
from pathlib import Path

from .usd_reader import newton_search_path, open_stage


def check_usd(path: str | Path) -> list[str]:
    """All validation errors of the file at ``path`` (warnings included), as ``"[validator] message (sites)"``
    lines; an empty list means the file passes."""
    from pxr import Ar, UsdValidation  # noqa: PLC0415

    stage = open_stage(path)
    # the dependency validator resolves without the stage's resolver context: give the default resolver the
    # Newton search path as well (added to PXR_AR_DEFAULT_SEARCH_PATH's entries)
    env = [p for p in os.environ.get("PXR_AR_DEFAULT_SEARCH_PATH", "").split(os.pathsep) if p]
    Ar.DefaultResolver.SetDefaultSearchPath([*env, newton_search_path()])
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    context = UsdValidation.ValidationContext(validators)
    with Ar.ResolverContextBinder(stage.GetPathResolverContext()):  # references into the Newton package resolve
        errors = context.Validate(stage)
    out = []
    for error in errors:
        validator = error.GetValidator()
        name = validator.GetMetadata().name if validator else error.GetName()
        sites = []
        for site in error.GetSites():
            if site.IsPrim():
                sites.append(str(site.GetPrim().GetPath()))
            elif site.IsProperty():
                sites.append(str(site.GetProperty().GetPath()))
            elif site.GetLayer():
                sites.append(site.GetLayer().identifier)
        where = f" ({', '.join(sites)})" if sites else ""
        out.append(f"[{name}] {error.GetType()}: {error.GetMessage()}{where}")
    return out
