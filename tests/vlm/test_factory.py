"""The factory: strings, errors that name what is accepted, registration, missing SDKs and keys."""

from __future__ import annotations

import pickle
import sys
from dataclasses import replace

import pytest

from zsip.errors import MissingDependencyError, ZsipError
from zsip.vlm import (
    PROVIDERS,
    MissingAPIKey,
    VLMSpecError,
    accepted_forms,
    make_vlm,
    parse_spec,
    register_provider,
)
from zsip.vlm.openai_client import OpenAICompatibleVLM, OpenAIVLM

FORMS = [
    "oracle", "openai:MODEL", "openai-compatible:MODEL@BASE_URL", "anthropic:MODEL", "gemini:MODEL",
    "hf:PATH_OR_ID", "replay:FILE", "files:DIR", "human",
]


def test_accepted_forms_are_the_design_strings():
    assert sorted(accepted_forms()) == sorted(FORMS)  # the oracle's row comes from an entry point


@pytest.mark.parametrize("spec", ["gpt4", "chatgpt:gpt-4o", "", "   ", "claude:claude-3"])
def test_unknown_provider_names_the_accepted_forms(spec):
    with pytest.raises(VLMSpecError) as ei:
        make_vlm(spec)
    msg = str(ei.value)
    assert all(f in msg for f in FORMS), msg
    assert isinstance(ei.value, ZsipError) and isinstance(ei.value, ValueError)


@pytest.mark.parametrize(
    "spec",
    ["openai", "openai:", "anthropic:  ", "hf:", "replay:", "openai-compatible:qwen", "openai-compatible:qwen@localhost:8000"],
)
def test_malformed_strings_name_the_accepted_forms(spec):
    with pytest.raises(VLMSpecError) as ei:
        make_vlm(spec)
    assert "accepted forms" in str(ei.value) and "openai-compatible:MODEL@BASE_URL" in str(ei.value)


def test_openai_compatible_model_may_hold_colons(monkeypatch):
    vlm = make_vlm("openai-compatible:qwen2.5vl:7b@http://127.0.0.1:11434/v1")
    assert isinstance(vlm, OpenAICompatibleVLM)
    assert vlm.model == "qwen2.5vl:7b" and vlm.base_url == "http://127.0.0.1:11434/v1"
    assert vlm.spec == "openai-compatible:qwen2.5vl:7b@http://127.0.0.1:11434/v1"
    assert vlm.settings.temperature == 0.0


def test_the_oracle_comes_from_an_entry_point_and_can_be_replaced(monkeypatch):
    import importlib.metadata

    eps = importlib.metadata.entry_points(group="zsip.vlm")
    assert "oracle" in eps.names and eps["oracle"].value == "zsip.oracle:OracleVLM"
    assert "oracle" in accepted_forms() and PROVIDERS["oracle"].constructor == "zsip.oracle:OracleVLM"
    monkeypatch.setitem(PROVIDERS, "oracle", PROVIDERS["oracle"])  # restored afterwards
    # as if the package that declares it were missing
    monkeypatch.setitem(PROVIDERS, "oracle", replace(PROVIDERS["oracle"], constructor="zsip._no_oracle_here:OracleVLM"))
    with pytest.raises(VLMSpecError, match="zsip._no_oracle_here"):
        make_vlm("oracle")

    made = {}

    class FakeOracle:
        def __init__(self, arg, *, spec, **settings):
            made.update(arg=arg, spec=spec, settings=settings)

    register_provider("oracle", FakeOracle)
    vlm = make_vlm("oracle", noise=0.2)
    assert isinstance(vlm, FakeOracle) and made == {"arg": "", "spec": "oracle", "settings": {"noise": 0.2}}
    assert parse_spec("oracle:0.1")[1] == "0.1"


def test_register_a_new_provider(monkeypatch):
    monkeypatch.setattr("zsip.vlm.factory.PROVIDERS", dict(PROVIDERS))
    register_provider("echo", lambda arg, spec, **kw: ("echo", arg, spec), form="echo:WORD", needs_arg=True)
    assert make_vlm("echo:hi") == ("echo", "hi", "echo:hi")
    assert "echo:WORD" in accepted_forms()
    with pytest.raises(VLMSpecError):
        make_vlm("echo:")


def test_missing_api_key_names_the_variable():
    with pytest.raises(MissingAPIKey) as ei:
        make_vlm("openai:gpt-4o")
    assert ei.value.env_var == "OPENAI_API_KEY" and "OPENAI_API_KEY" in str(ei.value)
    with pytest.raises(MissingAPIKey, match="ANTHROPIC_API_KEY"):
        make_vlm("anthropic:claude-3-5-sonnet-20241022")
    with pytest.raises(MissingAPIKey, match="GEMINI_API_KEY.*GOOGLE_API_KEY"):
        make_vlm("gemini:gemini-2.0-flash")
    with pytest.raises(MissingAPIKey, match="MY_GATEWAY_KEY"):
        make_vlm("openai:gpt-4o", api_key_env="MY_GATEWAY_KEY")


@pytest.mark.parametrize(
    ("spec", "module"),
    [("openai:gpt-4o", "openai"), ("anthropic:claude-3-5-sonnet", "anthropic"), ("gemini:gemini-2.0-flash", "google.genai")],
)
def test_missing_sdk_names_the_extra(monkeypatch, spec, module):
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` fail
    with pytest.raises(MissingDependencyError) as ei:
        make_vlm(spec)
    assert "pip install 'zsip[vlm]'" in str(ei.value)


def test_missing_transformers_names_the_hf_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "transformers", None)
    with pytest.raises(MissingDependencyError, match=r"zsip\[hf\]"):
        make_vlm(f"hf:{tmp_path}")


def test_settings_are_checked_and_the_client_pickles_without_its_key(monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-SECRET123")
    with pytest.raises(ZsipError, match="unknown setting"):
        make_vlm("openai:gpt-4o", temprature=0.5)
    vlm = make_vlm("openai:gpt-4o", temperature=0.3, max_tokens=77)
    assert isinstance(vlm, OpenAIVLM) and (vlm.settings.temperature, vlm.settings.max_tokens) == (0.3, 77)
    blob = pickle.dumps(vlm)
    assert b"SECRET123" not in blob
    again = pickle.loads(blob)
    assert again.sdk is not None and again.settings.max_tokens == 77  # rebuilt from the environment


def test_clients_and_wrappers_satisfy_the_protocol(tmp_path, monkeypatch):
    from zsip.vlm import VLM, RecordingVLM

    monkeypatch.setenv("OPENAI_API_KEY", "sk-test-SECRET123")
    vlm = make_vlm("openai:gpt-4o", prices={"gpt-4o": (1.0, 1.0)})
    rec = make_vlm("openai:gpt-4o", record=tmp_path / "c.jsonl")
    assert isinstance(vlm, VLM) and isinstance(rec, RecordingVLM) and isinstance(rec, VLM)
    assert make_vlm(rec) is rec and rec.spec == "openai:gpt-4o" and rec.usage is rec.inner.usage
    assert vlm.usage.prices.lookup("gpt-4o").input_per_mtok == 1.0
