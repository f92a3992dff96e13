"""Parameters: defaults come from the stage constructors; files and flags name only real ones."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from topolog.errors import ParameterError
from topolog.pipeline import params as params_module
from topolog.pipeline.params import Parameters


@dataclass(frozen=True, kw_only=True)
class _Alpha:
    nu: float = 0.35
    window: int = 20
    enabled: bool = True


@dataclass(frozen=True, kw_only=True)
class _Beta:
    window: int = 5
    mode: str = "fast"


@pytest.fixture(autouse=True)
def fake_stages(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(
        params_module, "STAGES", {"alpha": f"{__name__}:_Alpha", "beta": f"{__name__}:_Beta"}
    )


def test_resolved_lists_every_default() -> None:
    assert Parameters().resolved() == {
        "alpha": {"enabled": True, "nu": 0.35, "window": 20},
        "beta": {"mode": "fast", "window": 5},
    }


def test_flags_coerce_to_the_default_type_and_bare_names_resolve() -> None:
    p = Parameters().with_flags(["nu=1.4", "alpha.window=10", "enabled=false", "mode=slow"])
    assert p.kwargs("alpha") == {"nu": 1.4, "window": 10, "enabled": False}
    assert p.kwargs("beta") == {"mode": "slow"}
    assert _Alpha(**p.kwargs("alpha")).nu == 1.4


def test_ambiguous_unknown_and_badly_typed_flags_are_refused() -> None:
    with pytest.raises(ParameterError, match="ambiguous.*alpha.window.*beta.window"):
        Parameters().with_flags(["window=3"])
    with pytest.raises(ParameterError, match="unknown parameter 'tau'"):
        Parameters().with_flags(["tau=3"])
    with pytest.raises(ParameterError, match="expected int"):
        Parameters().with_flags(["alpha.window=wide"])
    with pytest.raises(ParameterError, match="NAME=VALUE"):
        Parameters().with_flags(["nu"])


def test_toml_file(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[alpha]\nnu = 2.0\n[beta]\nwindow = 7\n")
    p = Parameters.from_file(path)
    assert p.resolved()["alpha"]["nu"] == 2.0 and p.resolved()["beta"]["window"] == 7
    path.write_text("[gamma]\nx = 1\n")
    with pytest.raises(ParameterError, match=r"p\.toml: unknown parameter section \[gamma\]"):
        Parameters.from_file(path)
    path.write_text("[alpha\n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        Parameters.from_file(path)
    with pytest.raises(ParameterError, match="not found"):
        Parameters.from_file(tmp_path / "missing.toml")


def test_execution_options_are_not_recorded() -> None:
    from topolog.pipeline.params import EXECUTION_OPTIONS
    from topolog.pipeline.params import Parameters as RealParameters

    params_module.STAGES.update({"pipeline": "topolog.pipeline.options:PipelineOptions"})
    recorded = RealParameters().with_flags(["pipeline.decode_workers=0"]).resolved(execution=False)
    assert all(name not in recorded["pipeline"] for name in EXECUTION_OPTIONS["pipeline"])
    assert "decode_workers" in RealParameters().resolved()["pipeline"]

