"""Bad input through the command line: one clear line, exit 2, no traceback, nothing written."""
import pytest

from conftest import fcm_run, scene_text

GOOD = scene_text()


@pytest.mark.parametrize("text, words", [
    ("[domain\nwidth = 1", ["malformed TOML"]),
    (GOOD.replace("[domain]", "[domian]"), ["domian", "did you mean", "[domain]"]),
    (GOOD.replace("spacing = 0.5", "spacnig = 0.5"), ["spacnig", "spacing"]),
    (GOOD.replace("width = 10.0", 'width = "wide"', 1), ["width", "number"]),
    (GOOD.replace("spacing = 0.5", "spacing = 50.0"), ["spacing"]),
    (GOOD.replace("angle = 90.0", "angle = 130.0"), ["angle", "60"]),
    (GOOD.replace("x = 5.0", "x = 25.0"), ["off the surface"]),
    (GOOD.replace('"merging"]', '"merging", "grinding"]'), ["grinding"]),
    (GOOD.replace("linearize = false", "linearize = false\nbackground = [1, 2, 3, 4, 5, 6]"),
     ["background", "uniform"]),
    (GOOD.replace("spacing = 0.5", "spacing = 0.0005").replace("width = 10.0", "width = 2000.0", 1)
     .replace("depth = 5.0", "depth = 1000.0"), ["GiB", "available"]),
])
def test_bad_scene_gives_one_line_and_status_2(tmp_path, text, words):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    r = fcm_run([scene, "-o", tmp_path / "bad.h5"])
    assert r.returncode == 2, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w.lower() in lines[0].lower(), lines[0]
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


def test_missing_scene_file(tmp_path):
    r = fcm_run([tmp_path / "none.toml"])
    assert r.returncode == 2 and "none.toml" in r.stderr and "Traceback" not in r.stderr


def test_bad_initial_guess_file(write_scene, tmp_path):
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    r = fcm_run([write_scene(), "-o", tmp_path / "o.h5", "--initial-guess", junk])
    assert r.returncode == 2 and "junk.h5" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o.h5").exists()
