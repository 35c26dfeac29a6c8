"""A secured run's folder: 0700, and no file in it holds a password (the copied deployment file
is redacted, the plan files name the user only, the router's user file is gone once it opened)."""

import stat
import subprocess
import sys

from mcap.reader import make_reader

from genomz.deploy.run_folder import make_private_dir
from genomz.deploy.model import REDACTED, redact
from tests.genomz.deploy.test_launch import TWO_PROCESSES, write
from tests.support import ROOT, unique_ns

PASSWORDS = {"robot": "robot-pw-7c1e", "operator": "operator-pw-93ad", "viewer": "viewer-pw-d02b"}

SECURED = """
[zenoh]
router = true
component_user = "robot"
[zenoh.users]
robot = "{robot}"
operator = '{operator}'
viewer = "{viewer}"
[zenoh.acl]
operator = ["read", "call"]
viewer = ["read"]
[record]
path = "session.mcap"
"""


def test_a_secured_run_folder_is_private_and_holds_no_password(tmp_path):
    deployment = write(tmp_path, "secured.toml", TWO_PROCESSES.format(ns=unique_ns("secrets")) + SECURED.format(**PASSWORDS))
    run_dir = tmp_path / "run"
    out = subprocess.run([sys.executable, "-m", "genomz.cli", "launch", str(deployment), "--run-dir", str(run_dir)],
                         cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr  # the components authenticated: the password reached them
    assert stat.S_IMODE(run_dir.stat().st_mode) == 0o700
    files = sorted(p for p in run_dir.rglob("*") if p.is_file())
    names = {p.name for p in files}
    assert {"deployment.toml", "first.plan.json", "second.plan.json", "session.mcap"} <= names
    assert "zenoh-users.txt" not in names
    for p in files:
        data = p.read_bytes()
        leaked = [user for user, pw in PASSWORDS.items() if pw.encode() in data]
        assert not leaked, f"{p.name} holds the password of {leaked}"
    for name in ("deployment.toml", "first.plan.json", "second.plan.json"):
        assert stat.S_IMODE((run_dir / name).stat().st_mode) == 0o600, name
    copy = (run_dir / "deployment.toml").read_text()
    assert copy.count(REDACTED) == 3 and "viewer = [\"read\"]" in copy
    with open(run_dir / "session.mcap", "rb") as f:
        kept = [m.metadata for m in make_reader(f).iter_metadata() if m.name == "genomz.deployment"]
    assert kept and kept[0]["text"] == copy


def test_redaction_leaves_nothing_of_a_password_or_withholds_the_file():
    text = 'a = "s3cr\\u0065t"\nb = \'other\'\n# c = "kept"\n'
    assert redact(text, ["s3cret", "other"]) == f'a = "{REDACTED}"\nb = "{REDACTED}"\n# c = "kept"\n'
    in_a_comment = 'a = "s3cret"  # s3cret\n'
    assert "s3cret" not in redact(in_a_comment, ["s3cret"])
    assert redact(in_a_comment, ["s3cret"]).startswith("# the deployment file is not copied")
    assert redact(text, []) == text


def test_a_new_or_empty_run_folder_is_made_0700_and_a_used_one_keeps_its_mode(tmp_path):
    new, empty, used = tmp_path / "new", tmp_path / "empty", tmp_path / "used"
    empty.mkdir(mode=0o755)
    used.mkdir(mode=0o755)
    (used / "notes.txt").write_text("the user's own")
    for folder in (new, empty, used):
        make_private_dir(folder)
    assert [stat.S_IMODE(f.stat().st_mode) for f in (new, empty, used)] == [0o700, 0o700, 0o755]
