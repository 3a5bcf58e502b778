"""Bad bake settings: one-line error, exit code 2, nothing written. Runs before any heavy import."""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys

import pytest
from click.testing import CliRunner

from cubebake.cli import main
from cubebake.errors import SettingsError
from cubebake.settings import BakeSettings, full_chain_length, level_sizes

BAD = [
    (["--alpha-max", "0.5"], "--alpha-max must be a finite number >= 1"),
    (["--alpha-max", "nan"], "--alpha-max must be a finite number >= 1"),
    (["--size", "0"], "--size must be a positive whole number"),
    (["--size", "100000"], "larger than the limit"),
    (["--size", "64", "--mips", "8"], "--mips 8 does not fit a 64-texel face, whose full chain has 7 levels"),
    (["--mips", "0"], "--mips 0 does not fit"),
    (["--lobe", "cook"], "invalid value for '--lobe'"),
    (["--threads", "0"], "--threads must be a positive whole number"),
    (["--sh-order", "9"], "--sh-order must be 0 .. 4"),
    (["--range", "-1"], "--range must be a positive number"),
    (["--range", "lots"], "neither 'auto' nor a number"),
    (["--format", "png"], "invalid value for '--format'"),
]


@pytest.mark.parametrize("args,message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_settings_exit_2_and_write_nothing(tmp_path, args, message):
    source = tmp_path / "in.hdr"
    source.write_bytes(b"not read: settings are checked first")
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["bake", str(source), "-o", str(out), *args])
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert not out.exists()


def test_error_is_one_line(tmp_path):
    result = CliRunner().invoke(main, ["bake", "x.hdr", "-o", str(tmp_path / "o"), "--alpha-max", "0"])
    lines = [line for line in result.output.splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("cubebake: error: ")


def test_settings_are_frozen_and_validated():
    s = BakeSettings(size=64)
    assert s.mip_count == 7
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.size = 32  # frozen
    with pytest.raises(SettingsError):
        s.replace(lobe="cook")
    assert hash(s) == hash(BakeSettings(size=64))


def test_chain_sizes():
    assert full_chain_length(256) == 9
    assert level_sizes(256, 9) == [256, 128, 64, 32, 16, 8, 4, 2, 1]
    assert level_sizes(100, full_chain_length(100)) == [100, 50, 25, 12, 6, 3, 1]
    assert full_chain_length(1) == 1


def test_help_is_fast_and_imports_nothing_heavy():
    code = (
        "import sys, cubebake.cli; from click.testing import CliRunner; "
        "r = CliRunner().invoke(cubebake.cli.main, ['bake', '--help']); assert r.exit_code == 0; "
        "heavy = [m for m in ('numba', 'OpenImageIO', 'OpenEXR') if m in sys.modules]; "
        "assert not heavy, heavy"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_settings_registry_agrees_with_the_encoders():
    from cubebake.encode import ENCODING_SPECS
    from cubebake.io.dds import LEGACY_ENCODINGS
    from cubebake.settings import DDS_LEGACY_ENCODINGS, ENCODINGS, SCALED_ENCODINGS

    assert tuple(ENCODING_SPECS) == ENCODINGS
    assert SCALED_ENCODINGS == tuple(name for name, spec in ENCODING_SPECS.items() if spec.scaled)
    assert set(DDS_LEGACY_ENCODINGS) == set(LEGACY_ENCODINGS) - {"r8"}


@pytest.mark.parametrize(
    "kwargs,message",
    [
        (dict(encoding="rgba16f", range=4.0), "--range applies to the scaled encodings"),
        (dict(encoding="rgb10a2", formats=("dds",), dds_legacy=True), "--dds-legacy cannot describe the rgb10a2"),
        (dict(encoding="rgba8", dds_legacy=True), "--dds-legacy needs --format dds"),
    ],
)
def test_inconsistent_output_settings(kwargs, message):
    with pytest.raises(SettingsError, match=message):
        BakeSettings(**kwargs)


def test_every_public_name_resolves():
    import cubebake

    for name in cubebake.__all__:
        assert getattr(cubebake, name) is not None, name


def test_python_callers_may_pass_one_name_or_a_list():
    s = BakeSettings(formats="dds", emit_shader=["hlsl", "glsl"])
    assert s.formats == ("dds",) and s.emit_shader == ("hlsl", "glsl")
    assert hash(BakeSettings(formats=["exr", "dds"])) == hash(BakeSettings(formats=("exr", "dds")))
    with pytest.raises(SettingsError, match="--size must be a whole number, got True"):
        BakeSettings(size=True)


# -- issue 14: every setting validated up front ------------------------------------------------

WRONG_TYPES = [
    (dict(alpha_max="2048"), r"--alpha-max must be a number, got '2048'"),
    (dict(rotate_y="90"), r"--rotate-y must be a number, got '90'"),
    (dict(range="auto"), r"--range must be a positive number or None \(auto\), got 'auto'"),
    (dict(range=True), r"--range must be a positive number or None \(auto\), got True"),
    (dict(formats=None), r"--format must be a container name or a list of them, got None"),
    (dict(formats=[3]), r"--format must be a container name or a list of them, got \[3\]"),
    (dict(emit_shader=None), r"--emit-shader must be a shader language or a list of them, got None"),
    (dict(alpha_max=True), r"--alpha-max must be a number, got True"),
    (dict(gloss_scale=False, mapping="gloss"), r"--gloss-scale must be a number, got False"),
    (dict(sh_window_param="3", sh_window="hann"), r"--sh-window-param must be a number, got '3'"),
    (dict(size=256.0), r"--size must be a whole number, got 256\.0"),
    (dict(size="256"), r"--size must be a whole number, got '256'"),
    (dict(mips="3"), r"--mips must be a whole number or None, got '3'"),
    (dict(threads=2.0), r"--threads must be a whole number or None, got 2\.0"),
    (dict(irradiance_size=None), r"--irradiance-size must be a whole number, got None"),
    (dict(keep_base=1), r"--keep-base must be True or False, got 1"),
    (dict(normalize="yes"), r"--normalize must be True or False, got 'yes'"),
    (dict(exact=None), r"--exact must be True or False, got None"),
    (dict(lobe=None), r"--lobe must be one of phong, blinn, ggx, got None"),
    (dict(encoding=8), r"--encoding must be one of .*, got 8"),
    (dict(layout=3), r"--layout must be one of .* or None, got 3"),
    (dict(alpha_max=float("inf")), r"--alpha-max must be a finite number >= 1, got inf"),
    (dict(rotate_y=float("nan")), r"--rotate-y must be a finite number, got nan"),
    (dict(range=float("inf"), encoding="rgba8", formats="dds"), r"--range must be a positive number"),
]


@pytest.mark.parametrize("kwargs,message", WRONG_TYPES, ids=[repr(k) for k, _ in WRONG_TYPES])
def test_wrongly_typed_values_are_settings_errors(kwargs, message):
    with pytest.raises(SettingsError, match=message) as caught:
        BakeSettings(**kwargs)
    assert "; " in str(caught.value) and "\n" not in str(caught.value)  # one line with its fix


def test_values_are_stored_as_the_types_the_sidecar_writes():
    import numpy as np

    s = BakeSettings(
        size=np.int64(64),
        alpha_max=512,
        rotate_y=np.float32(90.0),
        keep_base=np.bool_(True),
        formats=["exr", "dds"],
        encoding="rgba8",
    )
    assert type(s.size) is int and type(s.alpha_max) is float and s.alpha_max == 512.0
    assert type(s.rotate_y) is float and type(s.keep_base) is bool and s.formats == ("exr", "dds")
    assert s == BakeSettings(
        size=64, alpha_max=512.0, rotate_y=90.0, keep_base=True, formats=("exr", "dds"), encoding="rgba8"
    )


DERIVED = [
    (
        dict(mapping="gloss", gloss_scale=2000.0),
        r"--gloss-scale 2000 with --gloss-bias 1 gives level 0 the lobe "
        r"exponent 2\^2001, outside 2\^-20 \.\. 2\^23",
    ),
    (dict(mapping="gloss", gloss_bias=-2000.0), r"gives level 8 the lobe exponent 2\^-2000, outside"),
    (dict(mapping="gloss", gloss_scale=20.0, gloss_bias=4.0), r"level 0 the lobe exponent 2\^24"),
    (dict(mapping="gloss", lobe="blinn", gloss_scale=30.0, gloss_bias=-4.0), r"level 0 the lobe exponent 2\^24"),
    (dict(alpha_max=1e300), r"--alpha-max 1e\+300 gives level 0 the lobe exponent 2\^996\.6, outside"),
]


@pytest.mark.parametrize("kwargs,message", DERIVED, ids=[repr(k) for k, _ in DERIVED])
def test_absurd_exponents_are_settings_errors(kwargs, message):
    with pytest.raises(SettingsError, match=message):
        BakeSettings(**kwargs)


def test_exponents_at_the_limits_are_accepted():
    BakeSettings(alpha_max=2.0**23)
    BakeSettings(mapping="gloss", gloss_scale=43.0, gloss_bias=-20.0)
    BakeSettings(mapping="gloss", lobe="blinn", gloss_scale=25.0, gloss_bias=0.0)


CONFLICTS = [
    (dict(mapping="gloss", alpha_max=4096.0), r"--alpha-max has no effect with the gloss mapping.*; drop --alpha-max"),
    (dict(gloss_scale=12.0), r"--gloss-scale applies to the gloss mapping only.*; pass mapping='gloss'"),
    (dict(gloss_bias=0.0), r"--gloss-bias applies to the gloss mapping only"),
    (
        dict(encoding="rgbm"),
        r"--encoding rgbm applies to DDS and KTX2 outputs, and only EXR is written .*; add "
        r"--format dds or --format ktx2, or drop --encoding",
    ),
    (dict(encoding="rgb9e5", formats="exr"), r"--encoding rgb9e5 applies to DDS and KTX2 outputs"),
    (dict(sh_order=0, sh_window="hann"), r"--sh-window hann has no effect at --sh-order 0"),
]


@pytest.mark.parametrize("kwargs,message", CONFLICTS, ids=[repr(k) for k, _ in CONFLICTS])
def test_explicit_conflicting_values_are_errors_from_python(kwargs, message):
    with pytest.raises(SettingsError, match=message):
        BakeSettings(**kwargs)


def test_defaults_never_conflict_from_python():
    BakeSettings(mapping="gloss")  # alpha_max keeps its default: not a conflict
    BakeSettings(encoding="rgba32f")  # changes the EXR files too
    BakeSettings(encoding="rgbm", formats=("exr", "ktx2"))
    BakeSettings(sh_order=0)


CLI_CONFLICTS = [
    (
        ["--alpha-max", "2048", "--gloss-scale", "10"],
        r"--alpha-max has no effect with the gloss mapping "
        r"\(--gloss-scale / --gloss-bias\).*; drop --alpha-max",
    ),
    (["--alpha-max", "512", "--gloss-bias", "2"], r"--alpha-max has no effect"),
    (["--encoding", "rgbm"], r"--encoding rgbm applies to DDS and KTX2 outputs, and only EXR is written"),
    (["--encoding", "rgba8", "--format", "exr"], r"--encoding rgba8 applies to DDS and KTX2 outputs"),
    (["--range", "auto"], r"--range applies to the scaled encodings .* not to rgba16f"),
    (["--range", "auto", "--encoding", "rgb9e5", "--format", "dds"], r"--range applies to the scaled encodings"),
    (["--sh-window-param", "0"], r"--sh-window-param 0 was given without a window"),
    (["--gloss-scale", "2000"], r"--gloss-scale 2000 with --gloss-bias 1 gives level 0 the lobe exponent 2\^2001"),
    (["--gloss-bias", "-2000"], r"gives level 8 the lobe exponent 2\^-2000"),
    (["--alpha-max", "1e30"], r"--alpha-max 1e\+30 gives level 0 the lobe exponent"),
]


@pytest.mark.parametrize("args,message", CLI_CONFLICTS, ids=[" ".join(a) for a, _ in CLI_CONFLICTS])
def test_conflicting_or_no_op_flags_exit_2_before_the_input_is_read(tmp_path, args, message):
    source = tmp_path / "in.hdr"
    source.write_bytes(b"not read: settings are checked first")  # reading it would be exit 1
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["bake", str(source), "-o", str(out), *args])
    assert result.exit_code == 2, result.output
    [line] = result.stderr.splitlines()
    assert line.startswith("cubebake: error: ") and "; " in line
    assert re.search(message, line), line
    assert not out.exists()


def test_flags_that_matter_are_accepted(tmp_path):
    """The same flags where they do something: the bake reads the input (and fails on it, exit 1)."""
    source = tmp_path / "in.hdr"
    source.write_bytes(b"not an image")
    for args in (
        ["--gloss-scale", "10"],
        ["--alpha-max", "512"],
        ["--encoding", "rgbm", "--format", "dds"],
        ["--encoding", "rgba32f"],
        ["--range", "auto", "--encoding", "rgba8", "--format", "ktx2"],
        ["--encoding", "rgba16f"],
    ):
        result = CliRunner().invoke(main, ["bake", str(source), "-o", str(tmp_path / "out"), *args])
        assert result.exit_code == 1, (args, result.output)
