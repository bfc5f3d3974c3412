"""camgeo._lookup.Lookup, the one name table behind every registry (camera models, camera-file formats,
dataset adapters, backbones / heads / models / datasets / formats / commands of dac_models' plugins)."""

from __future__ import annotations

import pytest

import camgeo
from camgeo._lookup import Lookup


class Clash(ValueError):
    pass


class Unknown(LookupError):
    pass


def test_names_aliases_and_did_you_mean():
    t: Lookup[int] = Lookup("widget", unknown_error=Unknown, clash_error=Clash, hint="Or build one.")
    t.add("alpha", 1, source="core")
    t.add("beta", 2, source="plugin 'x'")
    t.add_alias("a", "alpha", source="core")
    assert t.names() == ["alpha", "beta"] and t.aliases() == {"a": "alpha"} and len(t) == 2
    assert t.get("a") == 1 and t.resolve("a") == "alpha" and t.is_alias("a") and not t.is_alias("alpha")
    assert "a" in t and "beta" in t and "gamma" not in t and t.source("beta") == "plugin 'x'"
    with pytest.raises(Unknown, match=r"unknown widget 'alpah'\. Did you mean 'alpha'\? "
                                      r"Known widgets: alpha, beta\. Or build one\.") as ei:
        t.get("alpah")
    assert "\n" not in str(ei.value)
    with pytest.raises(Unknown, match="widget name must be a string"):
        t.get(3)  # type: ignore[arg-type]


def test_clashes_name_both_sources_and_the_same_object_is_welcome_again():
    t: Lookup[object] = Lookup("gadget", clash_error=Clash)
    obj = object()
    t.add("g", obj, source="module one")
    t.add("g", obj, source="module one")  # re-registering the very same object: a no-op
    with pytest.raises(Clash, match="gadget 'g' is registered twice: by module one and by plugin 'two'"):
        t.add("g", object(), source="plugin 'two'")
    with pytest.raises(Clash, match="alias 'g'.*clashes"):
        t.add_alias("g", "h", source="plugin 'three'")
    t.add_alias("h", "g", source="x")
    with pytest.raises(Clash, match="already an alias"):
        t.add("h", object(), source="y")
    with pytest.raises(TypeError, match="non-empty string"):
        t.add("", object())


def test_builtins_load_once_on_first_query():
    calls = []
    t: Lookup[int] = Lookup("thing", load=lambda: (calls.append(1), t.add("built", 0, source="builtin")))
    t.add("early", 1)  # registering does not load
    assert calls == []
    assert t.names() == ["built", "early"] and t.get("built") == 0
    t.names()
    assert calls == [1]


def test_the_camgeo_registries_speak_through_it():
    with pytest.raises(ValueError, match=r"unknown camera model 'kanala_brandt'\. Did you mean 'kannala_brandt'\?"):
        camgeo.model_class("kanala_brandt")

    class Twin(camgeo.Pinhole):
        model = "pinhole"

    from camgeo.cameras import register_model

    with pytest.raises(ValueError, match=r"camera model 'pinhole' is registered twice: by "
                                         r"camgeo\.cameras\.pinhole\.Pinhole and by .*Twin"):
        register_model(Twin)
    from camgeo.io._base import formats, register_format

    kalibr = formats()["kalibr"]
    assert register_format(kalibr) is kalibr  # the same format again: accepted
    import dataclasses

    with pytest.raises(ValueError, match=r"camera file format 'kalibr' is registered twice: by camgeo\.io\._kalibr "
                                         r"and by plugin 'mine'"):
        register_format(dataclasses.replace(kalibr), source="plugin 'mine'")


def test_a_failed_load_is_not_taken_for_a_complete_table():
    """A loader that raises (a broken built-in module, a plugin clash) raises again on the next query
    instead of leaving a half-filled table that answers 'unknown name'."""
    calls = []

    def load():
        calls.append(1)
        raise ImportError("broken built-in")

    t: Lookup[int] = Lookup("thing", load=load)
    for _ in range(2):
        with pytest.raises(ImportError, match="broken built-in"):
            t.names()
    assert calls == [1, 1]


def test_camera_registry_short_names_resolve_but_are_not_listed():
    """Kalibr / Basalt / OpenCV users' short names (``kb``, ``ds``, ``eucm``, ...) resolve to the registered
    classes everywhere a model name is taken, and every target is a registered model; listings and
    ``to_dict`` keep the registered names only."""
    import camgeo
    from camgeo.cameras._registry import MODEL_ALIASES

    models = camgeo.list_camera_models()
    for alias, name in MODEL_ALIASES.items():
        assert name in models and alias not in models
        assert camgeo.model_class(alias) is camgeo.model_class(name)
    ds = camgeo.camera_from_dict({"model": "ds", "width": 64, "height": 48,
                                  "params": dict(fx=30, fy=30, cx=31.5, cy=23.5, xi=-0.1, alpha=0.6)})
    assert ds.to_dict()["model"] == "double_sphere"


def test_exports_by_module_builds_the_facade_table_and_refuses_a_name_twice() -> None:
    from camgeo._lookup import exports_by_module

    assert exports_by_module({"a": ("x", "y"), ".b": ("z",)}) == {"x": "a", "y": "a", "z": ".b"}
    with pytest.raises(ValueError, match=r"'x' is exported from both 'a' and 'b'"):
        exports_by_module({"a": ("x",), "b": ("y", "x")})
