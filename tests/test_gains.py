"""Gain dataclasses, Table 3 presets, gene vectors and TOML gains files."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.gains import GAINS_TYPES, PRESETS, DSMRGains, DSTAGains, load_gains, save_gains
from cosim.core.errors import ConfigError

DSTA_KW = dict(K_p=(0.4, 0.4, 0.4), K_1=(0.5, 0.5, 0.5), K_2=(0.3, 0.3, 0.3),
               Omega_1=(0.02, 0.02, 0.02), Omega_2=(0.02, 0.02, 0.01))
DSMR_KW = dict(K_p=(0.8, 0.8, 0.8), q=(20.0, 20.0, 20.0), epsilon=(0.02, 0.02, 0.02))


# -- presets (docs/controllers.md, Table 3) --------------------------------------------------------------
@pytest.mark.parametrize("name, expected", [
    ("ga-dsta", DSTAGains(K_p=(0.0023, 0.1006, 0.3481), K_1=(0.0081, 0.0145, 0.0037),
                          K_2=(0.8750, 0.8628, 0.3212), Omega_1=(0.0009, 0.0008, 0.0006),
                          Omega_2=(0.0009, 0.0003, 0.0008))),
    ("dsta", DSTAGains(**DSTA_KW)),
    ("dsmr", DSMRGains(**DSMR_KW)),
])
def test_presets_are_table3(name, expected):
    assert PRESETS[name] == expected


def test_preset_names():
    assert tuple(PRESETS) == ("ga-dsta", "dsta", "dsmr")


# -- gene vectors ----------------------------------------------------------------------------
@pytest.mark.parametrize("name, n_genes", [("ga-dsta", 15), ("dsta", 15), ("dsmr", 9)])
def test_vector_roundtrip(name, n_genes):
    g = PRESETS[name]
    x = g.to_vector()
    assert x.shape == (n_genes,) and len(type(g).GENE_NAMES) == n_genes
    assert type(g).from_vector(x) == g


def test_gene_order():
    assert DSTAGains.GENE_NAMES[:4] == ("K_p_u", "K_p_v", "K_p_r", "K_1_u")
    assert DSTAGains.GENE_NAMES[-1] == "Omega_2_r"
    assert DSMRGains.GENE_NAMES == ("K_p_u", "K_p_v", "K_p_r", "q_u", "q_v", "q_r",
                                    "epsilon_u", "epsilon_v", "epsilon_r")
    x = PRESETS["ga-dsta"].to_vector()
    assert x[DSTAGains.GENE_NAMES.index("K_2_u")] == 0.8750


@pytest.mark.parametrize("cls, n", [(DSTAGains, 14), (DSTAGains, 16), (DSMRGains, 15)])
def test_from_vector_wrong_length(cls, n):
    with pytest.raises(ConfigError, match=f"got {n}"):
        cls.from_vector(np.ones(n))


# -- validation ------------------------------------------------------------------------------
@pytest.mark.parametrize("cls, kw, field, bad, message", [
    (DSTAGains, DSTA_KW, "K_p", (0.4, 0.0, 0.4), "entry v must be > 0"),
    (DSTAGains, DSTA_KW, "K_p", (-0.1, 0.4, 0.4), "entry u must be > 0"),
    (DSTAGains, DSTA_KW, "K_1", (0.5, math.nan, 0.5), "entry v must be finite"),
    (DSTAGains, DSTA_KW, "Omega_2", (0.1, 0.1, math.inf), "entry r must be finite"),
    (DSTAGains, DSTA_KW, "K_2", (0.3, 0.3), "expected 3 numbers"),
    (DSTAGains, DSTA_KW, "Omega_1", 0.02, "expected 3 numbers"),
    (DSMRGains, DSMR_KW, "q", (20.0, "20", 20.0), "entry v must be a number"),
    (DSMRGains, DSMR_KW, "epsilon", (0.1, True, 0.1), "entry v must be a number"),
    (DSMRGains, DSMR_KW, "K_p", (0.8, 0.8, 0.8, 0.8), "expected 3 numbers"),
])
def test_bad_gain_names_the_field(cls, kw, field, bad, message):
    with pytest.raises(ConfigError, match=f"{cls.__name__}.{field}: {message}"):
        cls(**{**kw, field: bad})


def test_gains_are_float_tuples():
    g = DSMRGains(K_p=np.array([1, 2, 3]), q=[20, 20, 20], epsilon=(0, 0, 0))
    assert g.K_p == (1.0, 2.0, 3.0) and all(type(x) is float for x in g.q)


def test_negative_non_kp_gains_are_allowed():
    # only K_p must be positive ((K_p B)^-1 must exist); the GA may explore the rest
    assert DSTAGains(**{**DSTA_KW, "Omega_1": (-0.1, 0.0, 0.1)}).Omega_1 == (-0.1, 0.0, 0.1)


# -- TOML files ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(PRESETS))
@pytest.mark.parametrize("options", [None, {}, {"nominal": "full", "tde_order": 1,
                                                "reference": "causal"}])
def test_toml_roundtrip(tmp_path, name, options):
    g = PRESETS[name]
    path = save_gains(tmp_path / "g.toml", g.law, g, options, comment="GA run 3\nseed 42")
    law, loaded, opts = load_gains(path)
    assert (law, loaded, opts) == (g.law, g, options or {})
    assert path.read_text().startswith("# GA run 3\n# seed 42\n")


def test_toml_roundtrip_is_bit_exact(tmp_path):
    g = DSTAGains.from_vector(np.random.default_rng(0).uniform(0.001, 1, 15))
    _, loaded, _ = load_gains(save_gains(tmp_path / "g.toml", "dsta", g))
    assert np.array_equal(loaded.to_vector(), g.to_vector())


def test_file_format(tmp_path):
    text = save_gains(tmp_path / "g.toml", "dsmr", PRESETS["dsmr"], {"nominal": "paper"}).read_text()
    assert text.splitlines()[0] == 'law = "dsmr"'
    assert "[gains]" in text and "K_p = [" in text and "[options]" in text


GOOD_DSTA = """law = "dsta"
[gains]
K_p = [0.4, 0.4, 0.4]
K_1 = [0.5, 0.5, 0.5]
K_2 = [0.3, 0.3, 0.3]
Omega_1 = [0.02, 0.02, 0.02]
Omega_2 = [0.02, 0.02, 0.01]
"""


@pytest.mark.parametrize("text, message", [
    (GOOD_DSTA.replace('law = "dsta"\n', ""), "missing field 'law'"),
    (GOOD_DSTA.replace('"dsta"', '"pid"'), "law = 'pid' is not valid; choose one of dsta, dsmr"),
    (GOOD_DSTA + "\n[extra]\na = 1\n", "unknown field 'extra'"),
    ('law = "dsta"\n', r"missing table \[gains\]"),
    (GOOD_DSTA.replace("K_1 =", "K_3 ="), r"\[gains\] unknown field 'K_3'"),
    (GOOD_DSTA.replace("Omega_2 = [0.02, 0.02, 0.01]\n", ""), r"\[gains\] missing field 'Omega_2'"),
    (GOOD_DSTA.replace("K_2 = [0.3, 0.3, 0.3]", "K_2 = [0.3, 0.3]"),
     r"\[gains\] K_2: expected 3 numbers"),
    (GOOD_DSTA.replace("K_2 = [0.3, 0.3, 0.3]", "K_2 = 0.3"), r"\[gains\] K_2: expected 3 numbers"),
    (GOOD_DSTA.replace("K_p = [0.4, 0.4, 0.4]", "K_p = [0.4, -0.4, 0.4]"),
     r"\[gains\] K_p: entry v must be > 0"),
    (GOOD_DSTA.replace("K_1 = [0.5, 0.5, 0.5]", 'K_1 = [0.5, "a", 0.5]'),
     r"\[gains\] K_1: entry v must be a number"),
    (GOOD_DSTA.replace("K_1 = [0.5, 0.5, 0.5]", "K_1 = [0.5, nan, 0.5]"),
     r"\[gains\] K_1: entry v must be finite"),
    (GOOD_DSTA.replace('law = "dsta"', 'law = "dsmr"'), r"\[gains\] unknown field 'K_1' for law 'dsmr'"),
    (GOOD_DSTA + "[options]\nsolver = 'x'\n", r"\[options\]: unknown option 'solver'"),
    (GOOD_DSTA + "[options]\nnominal = 'exact'\n",
     r"\[options\]: nominal = 'exact' is not valid; choose one of paper, diagonal, full"),
    (GOOD_DSTA + "[options]\ntde_order = 3\n", "tde_order = 3 is not valid; choose one of 0, 1, 2"),
    (GOOD_DSTA + "[options]\ntde_order = true\n", "tde_order = True is not valid"),
    (GOOD_DSTA + "[options]\nreference = 'future'\n", "choose one of preview, causal"),
    ("options = 3\n" + GOOD_DSTA, "'options' must be a table"),
    ("law = dsta\n", "invalid TOML"),
], ids=["no-law", "unknown-law", "unknown-top", "no-gains-table", "unknown-gain", "missing-gain",
        "short-gain", "scalar-gain", "negative-Kp", "string-gain", "nan-gain", "law-mismatch",
        "unknown-option", "bad-nominal", "bad-tde-order", "bool-tde-order", "bad-reference",
        "options-not-table", "bad-toml"])
def test_bad_file_names_file_and_field(tmp_path, text, message):
    path = tmp_path / "bad_gains.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_gains(path)
    assert str(path) in str(info.value)


def test_good_file_loads(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text(GOOD_DSTA + "[options]\ntde_order = 1\n")
    assert load_gains(path) == ("dsta", PRESETS["dsta"], {"tde_order": 1})


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="nope.toml: gains file not found"):
        load_gains(tmp_path / "nope.toml")


@pytest.mark.parametrize("law, gains, message", [
    ("dsmr", PRESETS["dsta"], "law 'dsmr' needs DSMRGains, got DSTAGains"),
    ("smc", PRESETS["dsta"], "law = 'smc' is not valid"),
])
def test_save_rejects_mismatch(tmp_path, law, gains, message):
    with pytest.raises(ConfigError, match=message):
        save_gains(tmp_path / "g.toml", law, gains)


def test_save_rejects_bad_option(tmp_path):
    with pytest.raises(ConfigError, match="unknown option 'T'"):
        save_gains(tmp_path / "g.toml", "dsta", PRESETS["dsta"], {"T": 0.01})


def test_gains_types_registry():
    assert GAINS_TYPES == {"dsta": DSTAGains, "dsmr": DSMRGains}
