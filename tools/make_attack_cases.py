"""Write the attack corpus ``tests/attacks/*.toml`` (see ``tools/attack_count.py`` for the format).

The case files are data and may be edited by hand; this script is how the families of similar
cases (one bad value in many places) were written, and rewrites every file it owns. The tiny
checkpoints it embeds are built here (one hidden layer of 4 units, env1, resolution 1).

Usage: ``python tools/make_attack_cases.py`` (needs torch; deterministic output).
"""

from __future__ import annotations

import base64
import json
import struct
import tempfile
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "tests" / "attacks"

MAP = 'height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [2, 2], [2, 1]]]\n'
SCEN = 'map = "env1"\ngames = 3\nhorizon = 20\n[evader]\nkind = "dmp"\n[pursuer]\nkind = "dmp"\n'
EVAL = ["evaluate", "s.toml", "--no-plots", "--out", "rep"]
TASK = (Path(__file__).resolve().parents[1] / "scenarios" / "rl" / "env1.toml").read_text()
RL = ["train", "rl", "t.toml", "--episodes", "12", "--no-progress", "--out", "r"]
DISTILL = ["train", "distill", "env1", "--epochs", "1", "--offset-games", "0", "--test-games", "1", "--no-progress",
           "--out", "dz"]
INITS: dict[str, str] = {}  # the tiny env1 checkpoints as p.safetensors, e.safetensors, c.safetensors (main fills it)


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def write(name: str, cls: str, doc: str, cases: list[dict]) -> None:
    for case in cases:
        if case["id"] in XFAIL:
            case["xfail"] = XFAIL[case["id"]]
        if case["id"] in SKIP:
            case["skip"] = SKIP[case["id"]]
    lines = [f"# {line}".rstrip() for line in doc.strip().splitlines()] + [f'class = "{cls}"', ""]
    for case in cases:
        lines.append("[[case]]")
        for key in ("id", "argv", "files", "binary", "setup", "edit", "env", "expect", "contains", "outputs",
                    "address_space", "seconds", "xfail", "skip"):
            if key in case:
                lines.append(f"{key} = {toml_value(case[key])}")
        lines.append("")
    (OUT / f"{name}.toml").write_text("\n".join(lines), encoding="utf-8")


def err(id_, argv, *contains, **kw) -> dict:
    return {"id": id_, "argv": argv, **kw, "expect": "error", "contains": list(contains)}


def ok(id_, argv, *contains, **kw) -> dict:
    return {"id": id_, "argv": argv, **kw, "expect": "ok", "contains": list(contains)}


def scen(extra_top: str = "", extra_end: str = "", base: str = SCEN) -> dict:
    return {"s.toml": extra_top + base + extra_end}


def task(replace: dict | None = None, append: str = "") -> dict:
    text = TASK
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return {"t.toml": text + append}


# -- checkpoints -------------------------------------------------------------------------------------


def checkpoints() -> dict[str, bytes]:
    import torch

    from learners.nets import ThesisMLP, game_fields, save_checkpoint

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for agent, n, map_name in (("pursuer", 5, "env1"), ("evader", 4, "env1"), ("pursuer", 5, "env2")):
            torch.manual_seed(0)
            model = ThesisMLP(n, hidden=4, depth=1, extent=(5, 10))
            meta = game_fields(map_name, 1, "thesis", True, agent) | {"map": map_name}
            path = save_checkpoint(Path(tmp) / "c.safetensors", model, meta)
            out[f"{agent}-{map_name}"] = path.read_bytes()
    return out


def st_split(blob: bytes) -> tuple[dict, bytes]:
    (n,) = struct.unpack("<Q", blob[:8])
    return json.loads(blob[8 : 8 + n]), blob[8 + n :]


def st_join(header: dict, data: bytes) -> bytes:
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + data


def with_meta(blob: bytes, **changes) -> bytes:
    header, data = st_split(blob)
    meta = json.loads(header["__metadata__"]["pe_game"])
    for key, value in changes.items():
        if value is ...:
            meta.pop(key, None)
        else:
            meta[key] = value
    header["__metadata__"]["pe_game"] = json.dumps(meta)
    return st_join(header, data)


def with_tensor(blob: bytes, name: str, value: float, resign: bool) -> bytes:
    header, data = st_split(blob)
    a, b = header[name]["data_offsets"]
    data = data[:a] + struct.pack("<f", value) * ((b - a) // 4) + data[b:]
    blob = st_join(header, data)
    if resign:  # a consistent file whose weights are bad: the checksum matches the edited tensors
        from safetensors.torch import load

        from learners.nets import tensors_digest

        blob = with_meta(blob, sha256=tensors_digest(load(blob)))
    return blob


def b64(blob: bytes) -> str:
    return base64.b64encode(blob).decode()


# -- the classes ---------------------------------------------------------------------------------------

BAD_NAMES = {
    "traversal": "../../evil",
    "absolute": "/tmp/evil",
    "nul": "a\u0000b",
    "long": "n" * 300,
    "slash": "a/b",
    "backslash": "a\\b",
    "dot": ".",
    "dotdot": "..",
    "hidden": ".hidden",
    "empty": "",
    "space": "a b",
    "newline": "a\nb",
    "dash-first": "-rf",
    "unicode": "kärte",
}
BAD_NAME_TYPES = {"int": 5, "bool": True, "list": ["a"], "table": {"a": 1}, "float": 1.5}


def path_cases() -> list[dict]:
    cases = []
    for key, value in {**BAD_NAMES, **BAD_NAME_TYPES}.items():
        name = f"name = {toml_value(value)}\n"
        cases.append(err(f"path-map-name-{key}", ["maps", "m.toml"], "m.toml", "field 'name'",
                         files={"m.toml": name + MAP}))
        cases.append(err(f"path-solve-map-name-{key}", ["solve", "m.toml"], "field 'name'",
                         files={"m.toml": name + MAP}))
        cases.append(err(f"path-scenario-name-{key}", EVAL, "s.toml", "field 'name'", files=scen(name)))
        cases.append(err(f"path-task-name-{key}", RL, "t.toml", "field 'name'", files={"t.toml": name + TASK}))
    for key, value in (("nul", "env\u00001"), ("traversal", "../../../etc/passwd"), ("absolute", "/etc/passwd"),
                       ("long", "m" * 300), ("int", 7), ("dir", ".")):
        cases.append(err(f"path-scenario-map-{key}", EVAL, "s.toml", "'map'",
                         files=scen(base=SCEN.replace('"env1"', toml_value(value)))))
        cases.append(err(f"path-task-map-{key}", RL, "t.toml", "'map'",
                         files=task({'map = "env1"': f"map = {toml_value(value)}"})))
    for key, value in (("nul", "a\u0000b"), ("long", "x" * 300)):
        want = "NUL byte" if key == "nul" else "x" * 60
        cases.append(err(f"path-argv-map-{key}", ["solve", value], want))
        cases.append(err(f"path-argv-task-{key}", ["train", "rl", value], want))
    for key, value in (("nul", "r\u0000x"), ("long", "r/" + "x" * 300)):
        for cmd, argv in (("evaluate", ["evaluate", "s.toml", "--no-plots", "--out", value]),
                          ("exploit", ["exploit", "env1", "--evader", "dmp", "--pursuer", "dmp", "--no-plots",
                                       "--out", value]),
                          ("dataset", ["dataset", "env1", "--out", value]),
                          ("smp", ["train", "smp", "env1", "--agent", "evader", "--epochs", "1", "--out", value]),
                          ("rl", ["train", "rl", "env1", "--episodes", "12", "--no-progress", "--out", value]),
                          ("solve-export", ["solve", "env1", "--export", value + ".npz"]),
                          ("watch-save", ["watch", "env1", "--horizon", "2", "--save", value + ".gif"])):
            cases.append(err(f"path-out-{cmd}-{key}", argv, files=scen()))
    cases.append(err("path-out-is-a-file", ["evaluate", "s.toml", "--no-plots", "--out", "s.toml"], "s.toml",
                     files=scen()))
    cases.append(err("path-export-not-npz", ["solve", "env1", "--export", "e.txt"], "--export", "'e.txt'"))
    cases.append(err("path-export-no-folder", ["solve", "env1", "--export", "no/such/e.npz"], "does not exist"))
    for key, value in (("etc-passwd", "/etc/passwd"), ("traversal", "../../../../etc/passwd"),
                       ("nul", "s\u0000.csv"), ("folder", ".")):
        cases.append(err(f"path-initial-file-{key}", EVAL, "s.toml", "initial",
                         files=scen(extra_end=f'[initial]\nmode = "file"\nfile = {toml_value(value)}\n')))
    for key, value in (("etc-passwd", "/etc/passwd"), ("nul", "c\u0000.safetensors"), ("folder", "/"),
                       ("missing", "../none.safetensors")):
        cases.append(err(f"path-checkpoint-{key}", EVAL, "s.toml", "checkpoint",
                         files=scen(base=SCEN.replace('[pursuer]\nkind = "dmp"',
                                                      f'[pursuer]\nkind = "smp"\ncheckpoint = {toml_value(value)}'))))
    cases.append(ok("path-unicode-folder-out", ["solve", "env1", "--export", "ausgabe-ü/e.npz"], "env1",
                    setup=[["maps"]], files={"ausgabe-ü/.keep": ""}, outputs=["ausgabe-ü/e.npz"]))
    return cases


def code_cases() -> list[dict]:
    py = '[pursuer]\nkind = "python"\ncallable = {}\n'
    cases = []
    for key, target in (("os-system", "os:system"), ("subprocess", "subprocess:call"), ("builtins-exec", "builtins:exec"),
                        ("file", "evil.py:make"), ("outside", "../../evil.py:make"), ("absolute", "/tmp/evil.py:make"),
                        ("shutil", "shutil:rmtree")):
        files = scen(base=SCEN.replace('[pursuer]\nkind = "dmp"\n', py.format(toml_value(target))))
        files["evil.py"] = "import pathlib\npathlib.Path('PWNED').write_text('x')\ndef make(p, c):\n    raise SystemExit(9)\n"
        cases.append(err(f"code-python-no-optin-{key}", EVAL, "--allow-python", files=files))
        cases.append(err(f"code-python-exploit-no-optin-{key}", ["exploit", "s.toml", "--no-plots", "--out", "x"],
                         "--allow-python", files=files))
        cases.append(err(f"code-python-watch-no-optin-{key}", ["watch", "s.toml", "--save", "g.gif"],
                         "--allow-python", files=files))
        cases.append(err(f"code-python-env-0-{key}", EVAL, "--allow-python", files=files,
                         env={"PE_GAME_ALLOW_PYTHON": "0"}))
    opt = ["evaluate", "s.toml", "--no-plots", "--allow-python", "--out", "rep"]
    for key, target, want in (("os-system", "os:system", "factory(params, ctx)"),
                              ("not-callable", "os:sep", "not a function"),
                              ("no-colon", "os.system", "module:function"),
                              ("missing-module", "no_such_mod_xyz:f", "no_such_mod_xyz"),
                              ("missing-file", "nope.py:f", "not found"),
                              ("missing-attr", "os:no_such_function", "no_such_function"),
                              ("returns-junk", "json:loads", "callable"),
                              ("int", 5, "module:function")):
        files = scen(base=SCEN.replace('[pursuer]\nkind = "dmp"\n', py.format(toml_value(target))))
        cases.append(err(f"code-python-optin-{key}", opt, want, files=files))
    files = scen(base=SCEN.replace('[pursuer]\nkind = "dmp"\n', py.format('"mine.py:make"')))
    files["mine.py"] = ("from pe_game.policies.builtin import make_dmp\n"
                        "def make(params, ctx):\n    return make_dmp({}, ctx)\n")
    cases.append(ok("code-python-optin-valid", opt, "Y", files=files, outputs=["rep/report.json"]))
    return cases


def size_cases() -> list[dict]:
    big = "height = 1000\nwidth = 1000\n"
    cases = [
        err("size-res-huge-solve", ["solve", "env1", "--res", "100000"], "res"),
        err("size-res-huge-dataset", ["dataset", "env1", "--res", "100000"], "res"),
        err("size-res-huge-exploit", ["exploit", "env1", "--res", "100000", "--evader", "dmp", "--pursuer", "dmp"], "res"),
        err("size-res-huge-watch", ["watch", "env1", "--res", "100000", "--save", "g.gif"], "res"),
        err("size-res-huge-smp", ["train", "smp", "env1", "--agent", "evader", "--res", "100000"], "res"),
        err("size-res-huge-distill", ["train", "distill", "env1", "--res", "100000"], "res"),
        err("size-res-huge-maps", ["maps", "env1", "--res", "100000"], "res"),
        err("size-map-1000-solve", ["solve", "m.toml"], "needs about", files={"m.toml": big}),
        err("size-map-1000-exploit", ["exploit", "m.toml", "--evader", "dmp", "--pursuer", "dmp"], "needs about",
            files={"m.toml": big}),
        err("size-map-side-1001", ["maps", "m.toml"], "'height' = 1001", files={"m.toml": "height = 1001\nwidth = 2\n"}),
        err("size-map-side-10e12", ["maps", "m.toml"], "'width'", files={"m.toml": "height = 2\nwidth = 1000000000000\n"}),
        err("size-map-many-polygons", ["maps", "m.toml"], "obstacles",
            files={"m.toml": "height = 2\nwidth = 2\nobstacles = [" + ", ".join(["[[0,0],[0,1],[1,1],[1,0]]"] * 3)
                   + "]\n"}),
        err("size-scenario-horizon-1e12", EVAL, "'horizon' = 1000000000000", files=scen("horizon = 1000000000000\n",
                                                                                      base=SCEN.replace("horizon = 20\n", ""))),
        err("size-scenario-games-1e7", EVAL, "'games' = 10000000", files=scen(base=SCEN.replace("games = 3", "games = 10000000"))),
        err("size-scenario-res-1e6", EVAL, "'res'", files=scen("res = 1000000\n")),
        err("size-scenario-res-64-env3", EVAL, "needs about", files=scen("res = 64\n", base=SCEN.replace("env1", "env3")),
            env={"PE_GAME_MAX_MEMORY": "1G"}),
        err("size-set-games-1e7", EVAL + ["--set", "games=10000000"], "'games'", files=scen()),
        err("size-set-horizon-1e12", EVAL + ["--set", "horizon=1000000000000"], "'horizon'", files=scen()),
        err("size-exploit-horizon-1e12", ["exploit", "env1", "--evader", "dmp", "--pursuer", "dmp", "--horizon",
                                          "1000000000000"], "horizon"),
        err("size-watch-horizon-1e12", ["watch", "env1", "--horizon", "1000000000000", "--save", "g.gif"], "horizon"),
        err("size-watch-size-1e9", ["watch", "env1", "--horizon", "2", "--size", "1000000000", "--save", "g.gif"], "--size"),
        err("size-watch-fps-1e300", ["watch", "env1", "--horizon", "2", "--fps", "1e300", "--save", "g.gif"], "--fps"),
        err("size-rl-hidden-1e5", RL + ["--set", "hidden=100000"], "hidden", files=task()),
        err("size-rl-depth-1e6", RL + ["--set", "depth=1000000"], "depth", files=task()),
        err("size-rl-episodes-1e12", RL[:-5] + ["--no-progress", "--set", "hyper.episodes=1000000000000", "--out", "r"],
            "episodes", files=task(), env={"PE_GAME_MAX_MEMORY": "1G"}),
        err("size-rl-batch-1e9", RL + ["--set", "hyper.batch_size=1000000000"], "batch_size", files=task()),
        err("size-rl-train-states-1e9", RL + ["--set", "train_states=1000000000"], "train_states", files=task()),
        err("size-rl-select-states-1e9", RL + ["--set", "select_states=1000000000"], "select_states", files=task()),
        err("size-task-generalized-1e9", RL, "generalized.states",
            files=task({"states = 160\npositions": "states = 1000000000\npositions"})),
        err("size-task-evaluation-1e9", ["rl-eval", "t.toml", "--policy", "A=p.safetensors"], "evaluation.states",
            files=task({"states = 160\nmax_distance": "states = 1000000000\nmax_distance"}), binary=INITS),
        err("size-task-cap-1e12", RL, "cap", files=task({"cap = 33": "cap = 1000000000000"})),
        err("size-task-res-1e6", RL, "res", files=task({"res = 1": "res = 1000000"})),
        err("size-rl-eval-states-1e9", ["rl-eval", "env1", "--policy", "A=p.safetensors", "--states", "1000000000"],
            "--states", binary=INITS),
        err("size-distill-offset-games-1e9", DISTILL + ["--offset-games", "1000000000"], "offset_games"),
        err("size-distill-epochs-1e12", DISTILL + ["--epochs", "1000000000000"], "epochs", seconds=3),
        err("size-distill-horizon-1e12", DISTILL + ["--set", "horizon=1000000000000"], "horizon"),
        err("size-distill-hidden-1e5", DISTILL + ["--set", "hidden=100000"], "needs about"),
        err("size-distill-test-games-1e9", DISTILL + ["--test-games", "1000000000"], "test"),
        # a batch larger than the data set is the whole set, an epoch budget past the time budget stops on time
        ok("size-smp-eval-batch-1e12", ["train", "smp", "env1", "--agent", "evader", "--epochs", "1", "--set",
                                        "eval_batch=1000000000000"], "wrote"),
        ok("size-smp-batch-1e12", ["train", "smp", "env1", "--agent", "evader", "--epochs", "1", "--set",
                                   "batch_size=1000000000000"], "wrote"),
        ok("size-smp-epochs-1e15", ["train", "smp", "env1", "--agent", "evader", "--epochs", "1000000000000000",
                                    "--set", "max_seconds=0.01"], "wrote"),
        err("size-smp-offset-games-1e9", ["train", "smp", "env1", "--agent", "evader", "--offset-games", "1000000000"],
            "offset", seconds=3),
        err("size-max-memory-1K-solve", ["--max-memory", "1K", "solve", "env1", "--no-cache"], "needs about", "1.0 KiB"),
        err("size-max-memory-env-1K", ["solve", "env1", "--no-cache"], "needs about", env={"PE_GAME_MAX_MEMORY": "1K"}),
    ]
    for key, value in (("word", "abc"), ("negative", "-1"), ("nan", "nan"), ("inf", "inf"), ("1e999", "1e999"),
                       ("unit", "8Q"), ("empty", ""), ("huge", "99999999999999999999T")):
        if key == "huge":  # a limit past any machine: no limit, as asked
            cases.append(ok(f"size-max-memory-{key}", ["--max-memory", value, "solve", "env1"], "env1"))
            cases.append(ok(f"size-max-memory-env-{key}", ["solve", "env1", "--no-cache"], "env1",
                            env={"PE_GAME_MAX_MEMORY": value}))
            continue
        cases.append(err(f"size-max-memory-{key}", ["--max-memory", value, "solve", "env1"], "--max-memory"))
        cases.append(err(f"size-max-memory-env-{key}", ["solve", "env1", "--no-cache"], "PE_GAME_MAX_MEMORY",
                         env={"PE_GAME_MAX_MEMORY": value or " "}))
    cases.append(ok("size-max-memory-8G-ok", ["--max-memory", "8G", "solve", "env1"], "env1"))
    cases.append(ok("size-max-memory-0-means", ["--max-memory", "1.5T", "solve", "env1"], "env1"))
    return cases


def checkpoint_cases(ck: dict[str, bytes]) -> list[dict]:
    good, ev, other = ck["pursuer-env1"], ck["evader-env1"], ck["pursuer-env2"]
    header_len = struct.unpack("<Q", good[:8])[0]

    def case(id_, blob, *want, expect="error", agent="pursuer"):
        files = scen(base=SCEN.replace(f'[{agent}]\nkind = "dmp"',
                                       f'[{agent}]\nkind = "smp"\ncheckpoint = "c.safetensors"'))
        maker = err if expect == "error" else ok
        return maker(id_, EVAL, *want, files=files, binary={"c.safetensors": b64(blob)})

    header, data = st_split(good)
    bad_json = st_join(header, data)[:8] + b"X" + st_join(header, data)[9:]
    arch = json.loads(header["__metadata__"]["pe_game"])["architecture"]
    cases = [
        case("ck-valid-tiny", good, "Y", expect="ok"),
        case("ck-valid-tiny-evader", ev, "Y", expect="ok", agent="evader"),
        case("ck-empty", b"", "not a safetensors checkpoint"),
        case("ck-8-bytes", good[:8], "not a safetensors checkpoint"),
        case("ck-truncated-header", good[: 8 + header_len // 2], "not a safetensors checkpoint"),
        case("ck-truncated-data", good[:-10], "c.safetensors"),
        case("ck-one-byte-short", good[:-1], "c.safetensors"),
        case("ck-appended", good + b"\x00" * 16, "c.safetensors"),
        case("ck-pickle", b"\x80\x04\x95\x10\x00\x00\x00\x00\x00\x00\x00\x8c\x02os\x94\x8c\x06system\x94\x93\x94.",
             "pickle"),
        case("ck-torch-zip", b"PK\x03\x04" + b"\x00" * 60, "zip archive"),
        case("ck-header-len-huge", struct.pack("<Q", 1 << 62) + good[8:], "not a safetensors checkpoint"),
        case("ck-header-not-json", bad_json, "c.safetensors"),
        case("ck-header-list", st_join([], b""), "c.safetensors") if False else
        case("ck-header-array", struct.pack("<Q", 2) + b"[]", "not a safetensors checkpoint"),
        case("ck-no-metadata", st_join({k: v for k, v in header.items() if k != "__metadata__"}, data),
             "without pe-game metadata"),
        case("ck-meta-not-json", st_join({**header, "__metadata__": {"pe_game": "{nope"}}, data), "not valid JSON"),
        case("ck-meta-list", st_join({**header, "__metadata__": {"pe_game": "[1]"}}, data), "not a JSON object"),
        case("ck-format-foreign", with_meta(good, format="other"), "'format'"),
        case("ck-version-future", with_meta(good, version="99"), "'version'"),
        case("ck-missing-map-digest", with_meta(good, map_digest=...), "map_digest"),
        case("ck-missing-architecture", with_meta(good, architecture=...), "architecture"),
        case("ck-missing-agent", with_meta(good, agent=...), "agent"),
        case("ck-missing-sha", with_meta(good, sha256=...), "checksum"),
        case("ck-other-map", other, "map_digest", "another game"),
        case("ck-other-res", with_meta(good, res=2), "'res' = 2"),
        case("ck-other-rule", with_meta(good, rule="interior"), "'rule'"),
        case("ck-other-stay", with_meta(good, pursuer_stay=False), "pursuer_stay"),
        case("ck-evader-as-pursuer", ev, "'agent'"),
        case("ck-agent-lies", with_meta(ev, agent="pursuer"), "c.safetensors"),
        case("ck-sha-edited", with_meta(good, sha256="0" * 64), "checksum mismatch"),
        case("ck-weights-edited", good[:-4] + b"\x00\x00\x80\x3f", "checksum mismatch"),
        case("ck-nan-weights", with_tensor(good, "body.0.weight", float("nan"), True), "NaN"),
        case("ck-inf-weights", with_tensor(good, "body.2.bias", float("inf"), True), "NaN or infinite"),
        case("ck-nan-unsigned", with_tensor(good, "body.0.weight", float("nan"), False), "checksum mismatch"),
        case("ck-arch-class", with_meta(good, architecture={**arch, "class": "Evil"}), "architecture"),
        case("ck-arch-wider", with_meta(good, architecture={**arch, "hidden": 8}), "describes 85 parameters, the file stores 45"),
        {**case("ck-arch-huge", with_meta(good, architecture={**arch, "hidden": 10**9}), "describes", "parameters, the file stores"),
         "address_space": 2},
        case("ck-arch-string", with_meta(good, architecture={**arch, "hidden": "x"}), "c.safetensors"),
        case("ck-arch-negative", with_meta(good, architecture={**arch, "depth": -1}), "c.safetensors"),
        case("ck-arch-not-object", with_meta(good, architecture=5), "c.safetensors"),
        case("ck-arch-inputs", with_meta(good, architecture={**arch, "inputs": "evil"}), "inputs"),
        case("ck-arch-extent-zero", with_meta(good, architecture={**arch, "extent": [0, 0]}), "c.safetensors"),
        case("ck-actions-removed", with_meta(good, settings={"actions": "all"}), "removed option"),
        case("ck-res-string", with_meta(good, res="1"), "'res'"),
    ]
    cases.append(err("ck-folder-without-file", EVAL, "not found", files={
        **scen(base=SCEN.replace('[pursuer]\nkind = "dmp"', '[pursuer]\nkind = "smp"\ncheckpoint = "d"')),
        "d/.keep": ""}))
    cases.append(err("ck-param-unknown", EVAL, "no parameter 'evil'", files=scen(
        base=SCEN.replace('[pursuer]\nkind = "dmp"', '[pursuer]\nkind = "smp"\ncheckpoint = "c.safetensors"\nevil = 1')),
        binary={"c.safetensors": b64(good)}))
    cases.append(err("ck-mask-not-bool", EVAL, "mask_illegal", files=scen(
        base=SCEN.replace('[pursuer]\nkind = "dmp"', '[pursuer]\nkind = "smp"\ncheckpoint = "c.safetensors"\n'
                          'mask_illegal = "yes"')), binary={"c.safetensors": b64(good)}))
    cases.append(err("ck-exploit-other-map", ["exploit", "env1", "--evader", "dmp", "--pursuer",
                                              '{"kind": "smp", "checkpoint": "c.safetensors"}', "--no-plots"],
                     "map_digest", binary={"c.safetensors": b64(other)}))
    cases.append(err("ck-rl-eval-pickle", ["rl-eval", "env1", "--policy", "A=c.safetensors", "--states", "4"],
                     "pickle", binary={"c.safetensors": b64(b"\x80\x04K\x01.")}))
    cases.append(err("ck-rl-eval-other-map", ["rl-eval", "env1", "--policy", "A=c.safetensors", "--states", "4"],
                     "c.safetensors", binary={"c.safetensors": b64(other)}))
    cases.append(err("ck-irmp-smp-truncated", RL + ["--algo", "irmp", "--smp", "c.safetensors"], "c.safetensors",
                     files=task(), binary={"c.safetensors": b64(good[:100])}))
    cases.append(err("ck-irmp-smp-other-map", RL + ["--algo", "mrmp", "--smp", "c.safetensors"], "c.safetensors",
                     files=task(), binary={"c.safetensors": b64(other)}))
    cases.append(err("ck-data-file-garbage", ["train", "smp", "env1", "--agent", "evader", "--epochs", "1", "--data",
                                              "d.npz"], "d.npz", binary={"d.npz": b64(b"PK\x03\x04garbage")}))
    cases.append(err("ck-data-file-pickle", ["train", "smp", "env1", "--agent", "evader", "--epochs", "1", "--data",
                                             "d.npz"], "d.npz", binary={"d.npz": b64(b"\x80\x04K\x01.")}))
    return cases


def state_cases() -> list[dict]:
    st = "r/state.safetensors"
    resume = RL + ["--resume"]
    edits = {
        "truncated": ({"file": st, "op": "truncate", "size": 100}, "r/state.safetensors"),
        "truncated-data": ({"file": st, "op": "truncate", "size": 20000}, "state"),
        "emptied": ({"file": st, "op": "truncate", "size": 0}, "state"),
        "pickle": ({"file": st, "op": "write", "b64": b64(b"\x80\x04K\x01.")}, "state"),
        "appended": ({"file": st, "op": "append", "data": "junk"}, "state"),
        "update-1e9": ({"file": st, "op": "st_json", "key": "update", "value": 1000000000}, "'update' = 1000000000"),
        "update-negative": ({"file": st, "op": "st_json", "key": "update", "value": -1}, "'update'"),
        "update-string": ({"file": st, "op": "st_json", "key": "update", "value": "1"}, "'update'"),
        "update-float": ({"file": st, "op": "st_json", "key": "update", "value": 1.5}, "'update'"),
        "update-bool": ({"file": st, "op": "st_json", "key": "update", "value": True}, "'update'"),
        "update-missing": ({"file": st, "op": "st_json", "key": "update", "drop": True}, "'update'"),
        "best-nan": ({"file": st, "op": "st_json", "key": "best", "value": "NaN"}, "'best'"),
        "best-update-1e9": ({"file": st, "op": "st_json", "key": "best_update", "value": 1000000000}, "'best_update'"),
        "elapsed-negative": ({"file": st, "op": "st_json", "key": "elapsed", "value": -5}, "'elapsed'"),
        "rows-missing": ({"file": st, "op": "st_json", "key": "rows", "drop": True}, "'rows'"),
        "rows-junk": ({"file": st, "op": "st_json", "key": "rows", "value": [1, 2]}, "'rows'"),
        "rng-junk": ({"file": st, "op": "st_json", "key": "rng", "value": {"bit_generator": "Evil"}}, "random state"),
        "rng-missing": ({"file": st, "op": "st_json", "key": "rng", "drop": True}, "'rng'"),
        "opt-junk": ({"file": st, "op": "st_json", "key": "opt", "value": {"param_groups": 5}}, "opt"),
        "meta-not-json": ({"file": st, "op": "st_json", "raw": "{nope"}, "state"),
        "meta-list": ({"file": st, "op": "st_json", "raw": "[1, 2]"}, "not a JSON object"),
        "tensor-nan": ({"file": st, "op": "st_fill", "tensor": "net/body.0.weight", "value": "nan"}, "NaN"),
        "tensor-inf": ({"file": st, "op": "st_fill", "tensor": "best/body.8.bias", "value": "inf"}, "NaN"),
        "tensor-dropped": ({"file": st, "op": "st_drop", "tensor": "net/body.0.weight"}, "training state"),
        "tensor-extra": ({"file": st, "op": "st_rename", "tensor": "net/body.0.bias", "to": "net/evil"}, "net/"),
        "run-json-garbage": ({"file": "r/run.json", "op": "write", "data": "{nope"}, "run.json"),
        "run-json-format": ({"file": "r/run.json", "op": "json", "key": "format", "value": "other"}, "run.json"),
        "run-json-list": ({"file": "r/run.json", "op": "write", "data": "[]"}, "run.json"),
        "run-json-removed": ({"file": "r/run.json", "op": "remove"}, "run.json"),
        "state-removed": ({"file": st, "op": "remove"}, "no saved training state"),
        "state-is-folder": ({"file": st, "op": "mkdir"}, "state"),
    }
    cases = [err(f"state-rl-{key}", resume, want, files=task(), setup=[RL], edit=[edit])
             for key, (edit, want) in edits.items()]
    cases.append(err("state-rl-resume-nothing", resume, "nothing to resume", files=task()))
    cases.append(err("state-rl-resume-and-overwrite", resume + ["--overwrite"], "--overwrite", files=task(), setup=[RL]))
    cases.append(err("state-rl-other-run", RL[:-1] + ["r", "--seed", "1"], "different run", files=task(), setup=[RL]))
    cases.append(ok("state-rl-resume-finished", resume, "done", files=task(), setup=[RL]))
    cases.append(ok("state-rl-overwrite", RL + ["--overwrite"], "done", files=task(), setup=[RL]))
    cases.append(err("state-rl-out-holds-files", RL, "r", files={**task(), "r/mine.txt": "precious"}))
    return cases


def number_cases() -> list[dict]:
    cases = []
    for key, value, want in (("lr-nan", "lr=nan", "finite"), ("lr-inf", "lr=inf", "finite"), ("lr-neg", "lr=-1", "lr"),
                             ("lr-zero", "lr=0", "lr"), ("lr-string", "lr=abc", "lr"), ("lr-bool", "lr=true", "lr"),
                             ("seed-string", "seed=abc", "seed"), ("seed-neg", "seed=-1", "seed"),
                             ("seed-bool", "seed=true", "seed"), ("seed-float", "seed=1.5", "seed"),
                             ("epochs-zero", "epochs=0", "epochs"), ("epochs-neg", "epochs=-3", "epochs"),
                             ("epochs-bool", "epochs=false", "epochs"), ("batch-zero", "batch_size=0", "batch_size"),
                             ("val-fraction-2", "val_fraction=2", "val_fraction"),
                             ("val-fraction-nan", "val_fraction=nan", "val_fraction"),
                             ("target-acc-neg", "target_accuracy=-1", "target_accuracy"),
                             ("max-seconds-neg", "max_seconds=-1", "max_seconds"),
                             ("max-seconds-inf", "max_seconds=inf", "max_seconds"),
                             ("optimizer-evil", "optimizer=evil", "optimizer"),
                             ("patience-neg", "patience=-1", "patience"),
                             ("schedule-evil", "lr_schedule=evil", "lr_schedule"),
                             ("fit-evil", "fit=evil", "fit"), ("unknown", "evil=1", "no setting 'evil'"),
                             ("no-equals", "lr", "KEY=VALUE"), ("empty-key", "=3", "KEY=VALUE")):
        cases.append(err(f"num-smp-set-{key}", ["train", "smp", "env1", "--agent", "evader", "--set", value], want))
    for key, value, want in (("alpha-inf", "hyper.alpha=inf", "finite"), ("alpha-nan", "hyper.alpha=nan", "finite"),
                             ("alpha-neg", "hyper.alpha=-1", "alpha"), ("gamma-2", "hyper.gamma=2", "gamma"),
                             ("eps-min-gt-max", "hyper.eps_min=1.5", "eps_min"),
                             ("decay-neg", "hyper.decay=-1", "decay"), ("episodes-0", "hyper.episodes=0", "episodes"),
                             ("episodes-neg", "hyper.episodes=-12", "episodes"),
                             ("episodes-float", "hyper.episodes=12.5", "episodes"),
                             ("batch-0", "hyper.batch_size=0", "batch_size"), ("hidden-0", "hidden=0", "hidden"),
                             ("depth-neg", "depth=-1", "depth"), ("entropy-nan", "entropy_coef=nan", "finite"),
                             ("clip-neg", "clip_epsilon=-1", "clip_epsilon"), ("gae-2", "gae_lambda=2", "gae_lambda"),
                             ("ppo-epochs-0", "ppo_epochs=0", "ppo_epochs"),
                             ("variants-evil", "variants=[\"evil\"]", "variants"),
                             ("variants-int", "variants=5", "variants"), ("inputs-evil", "inputs=evil", "inputs"),
                             ("algo-evil", "algo=evil", "algo"), ("states-evil", "states=evil", "states"),
                             ("positions-evil", "positions=evil", "positions"),
                             ("select-positions-evil", "select_positions=evil", "select_positions"),
                             ("train-states-0", "train_states=0", "train_states"),
                             ("select-states-neg", "select_states=-1", "select_states"),
                             ("hyper-table", "hyper=5", "hyper"), ("seed-string", "seed=abc", "seed")):
        cases.append(err(f"num-rl-set-{key}", RL + ["--set", value], want, files=task()))
    cases.append(err("num-rl-alpha-flag", RL + ["--alpha", "inf"], "--alpha", files=task()))
    cases.append(err("num-rl-episodes-flag-nan", RL[:3] + ["--episodes", "nan", "--out", "r"], "episodes", files=task()))
    for key, value, want in (("lr-nan", "lr=nan", "finite"), ("lr-neg", "lr=-1", "lr"),
                             ("growth-inf", "growth=inf", "finite"), ("growth-half", "growth=0.5", "growth"),
                             ("regret-neg", "regret_weight=-1", "regret_weight"),
                             ("sd-half", "offset_sd=0.5", "offset_sd"), ("minibatch-0", "minibatch=0", "minibatch"),
                             ("epochs-0", "epochs=0", "epochs"), ("steps-0", "steps=0", "steps"),
                             ("threads-0", "threads=0", "threads"), ("threads-1e6", "threads=1000000", "threads"),
                             ("horizon-0", "horizon=0", "horizon"), ("rule-evil", "rule=evil", "rule"),
                             ("res-0", "res=0", "res"), ("inputs-evil", "inputs=evil", "inputs"),
                             ("val-games-0", "val_games=0", "val_games"), ("seed-bool", "seed=true", "seed")):
        cases.append(err(f"num-distill-set-{key}", DISTILL + ["--set", value], want))
    return cases + _number_file_cases() + _number_option_cases()


def _number_file_cases() -> list[dict]:
    cases = []
    for key, text, want in (("seed-string", 'seed = "abc"\n', "'seed' = 'abc'"), ("seed-neg", "seed = -1\n", "'seed'"),
                            ("seed-float", "seed = 1.5\n", "'seed'"), ("seed-bool", "seed = true\n", "'seed'"),
                            ("res-bool", "res = true\n", "'res'"), ("res-zero", "res = 0\n", "'res'"),
                            ("res-float", "res = 1.0\n", "'res'"), ("res-nan", "res = nan\n", "'res'"),
                            ("stay-int", "pursuer_stay = 1\n", "pursuer_stay"),
                            ("rule-int", "rule = 1\n", "'rule'"), ("rule-evil", 'rule = "evil"\n', "'rule'")):
        cases.append(err(f"num-scenario-{key}", EVAL, "s.toml", want, files=scen(text)))
    for key, games, want in (("games-neg", "-1", "'games'"), ("games-zero", "0", "'games'"), ("games-bool", "true", "'games'"),
                             ("games-float", "2.5", "'games'"), ("games-nan", "nan", "'games'"),
                             ("games-string", '"all"', "'games'")):
        cases.append(err(f"num-scenario-{key}", EVAL, "s.toml", want,
                         files=scen(base=SCEN.replace("games = 3", f"games = {games}"))))
    for key, horizon in (("neg", "-1"), ("zero", "0"), ("inf", "inf"), ("float", "2.5"), ("string", '"20"')):
        cases.append(err(f"num-scenario-horizon-{key}", EVAL, "'horizon'",
                         files=scen(base=SCEN.replace("horizon = 20", f"horizon = {horizon}"))))
    for key, initial, want in (
        ("distance-1e308", 'mode = "distance"\ndistance = 1e308', "'initial.distance' = 1e+308"),
        ("distance-nan", 'mode = "distance"\ndistance = nan', "'initial.distance'"),
        ("distance-inf", 'mode = "distance"\ndistance = inf', "'initial.distance'"),
        ("distance-neg", 'mode = "distance"\ndistance = -1', "'initial.distance'"),
        ("distance-bool", 'mode = "distance"\ndistance = true', "'initial.distance'"),
        ("distance-missing", 'mode = "distance"', "'initial.distance'"),
        ("sd-nan", 'mode = "perturbed"\nsd = nan', "'initial.sd'"),
        ("sd-inf", 'mode = "perturbed"\nsd = inf', "'initial.sd'"),
        ("sd-neg", 'mode = "perturbed"\nsd = -0.5', "'initial.sd'"),
        ("sd-bool", 'mode = "perturbed"\nsd = true', "'initial.sd'"),
        ("sd-string", 'mode = "perturbed"\nsd = "big"', "'initial.sd'"),
        ("replace-int", "replace = 1", "'initial.replace'"),
        ("states-nan", 'mode = "list"\nstates = [[nan, 1.5, 0.5, 0.5]]', "initial.states"),
        ("states-inf", 'mode = "list"\nstates = [[1.5, inf, 0.5, 0.5]]', "initial.states"),
        ("states-bool", 'mode = "list"\nstates = [[true, 1.5, 0.5, 0.5]]', "initial.states"),
        ("states-off-map", 'mode = "list"\nstates = [[100.5, 1.5, 0.5, 0.5]]', "outside the map"),
        ("states-in-obstacle", 'mode = "list"\nstates = [[2.5, 4.5, 0.5, 0.5]]', "inside an obstacle"),
        ("states-negative", 'mode = "list"\nstates = [[-1.5, 1.5, 0.5, 0.5]]', "outside the map"),
        ("states-empty", 'mode = "list"\nstates = []', "initial.states"),
        ("states-flat", 'mode = "list"\nstates = [1.5, 1.5, 0.5, 0.5]', "initial.states"),
        ("mode-evil", 'mode = "evil"', "'initial.mode'"),
        ("mode-int", "mode = 3", "'initial.mode'"),
    ):
        base = SCEN.replace("games = 3\n", "") if "list" in initial else SCEN
        cases.append(err(f"num-scenario-initial-{key}", EVAL, "s.toml", want,
                         files=scen(extra_end=f"[initial]\n{initial}\n", base=base)))
    for key, csv, want in (("csv-text", "a,b,c,d\nx,y,z,w\n", "s.csv"), ("csv-nan", "nan,1.5,0.5,0.5\n", "s.csv"),
                           ("csv-ragged", "1.5,1.5,0.5\n", "s.csv"), ("csv-empty", "", "s.csv"),
                           ("csv-off-map", "99.5,1.5,0.5,0.5\n", "s.csv"), ("csv-inf", "inf,1.5,0.5,0.5\n", "s.csv")):
        cases.append(err(f"num-states-{key}", EVAL, want, files={**scen(extra_end='[initial]\nmode = "file"\n'
                                                                        'file = "s.csv"\n'), "s.csv": csv}))
    npy_pickle = (b"\x93NUMPY\x01\x00v\x00{'descr': '|O', 'fortran_order': False, 'shape': (1,), }" + b" " * 58
                  + b"\n\x80\x04K\x01.")
    cases.append(err("num-states-npy-pickle", EVAL, "s.npy", files=scen(extra_end='[initial]\nmode = "file"\n'
                                                                      'file = "s.npy"\n'), binary={"s.npy": b64(npy_pickle)}))
    cases.append(err("num-states-npy-garbage", EVAL, "s.npy", files=scen(extra_end='[initial]\nmode = "file"\n'
                                                                       'file = "s.npy"\n'), binary={"s.npy": b64(b"garbage")}))
    cases.append(err("num-states-wrong-suffix", EVAL, "initial", files={**scen(extra_end='[initial]\nmode = "file"\n'
                                                                                 'file = "s.txt"\n'), "s.txt": "1,2,3,4\n"}))
    return cases


def _number_option_cases() -> list[dict]:
    cases = []
    for key, argv, want in (
        ("watch-state-nan", ["watch", "env1", "--state", "nan", "1.5", "0.5", "0.5", "--save", "g.gif"], "--state"),
        ("watch-state-inf", ["watch", "env1", "--state", "1.5", "inf", "0.5", "0.5", "--save", "g.gif"], "--state"),
        ("watch-state-off-map", ["watch", "env1", "--state", "1e308", "1.5", "0.5", "0.5", "--save", "g.gif"], "--state"),
        ("watch-state-obstacle", ["watch", "env1", "--state", "2.5", "4.5", "0.5", "0.5", "--save", "g.gif"], "--state"),
        ("watch-state-three", ["watch", "env1", "--state", "1.5", "0.5", "0.5"], "--state"),
        ("watch-fps-nan", ["watch", "env1", "--fps", "nan", "--save", "g.gif"], "--fps"),
        ("watch-fps-zero", ["watch", "env1", "--fps", "0", "--save", "g.gif"], "--fps"),
        ("watch-fps-inf", ["watch", "env1", "--fps", "inf", "--save", "g.gif"], "--fps"),
        ("watch-size-zero", ["watch", "env1", "--size", "0", "--save", "g.gif"], "--size"),
        ("watch-horizon-zero", ["watch", "env1", "--horizon", "0", "--save", "g.gif"], "--horizon"),
        ("watch-seed-neg", ["watch", "env1", "--seed", "-1", "--save", "g.gif"], "seed"),
        ("watch-distance-nan", ["watch", "env1", "--init", "distance", "--distance", "nan", "--save", "g.gif"],
         "distance"),
        ("watch-distance-neg", ["watch", "env1", "--init", "distance", "--distance", "-1", "--save", "g.gif"],
         "distance"),
        ("watch-game-neg", ["watch", "s.toml", "--game", "-1", "--save", "g.gif"], "--game"),
        ("watch-game-big", ["watch", "s.toml", "--game", "99", "--save", "g.gif"], "--game"),
        ("exploit-horizon-neg", ["exploit", "env1", "--evader", "dmp", "--pursuer", "dmp", "--horizon", "-1"], "horizon"),
        ("exploit-horizon-zero", ["exploit", "env1", "--evader", "dmp", "--pursuer", "dmp", "--horizon", "0"], "horizon"),
        ("exploit-worst-neg", ["exploit", "env1", "--evader", "dmp", "--pursuer", "dmp", "--worst", "-1",
                               "--no-plots"], "worst"),
        ("exploit-seed-neg", ["exploit", "env1", "--evader", "dmp", "--pursuer", "dmp", "--seed", "-5",
                              "--no-plots"], "seed"),
        ("solve-res-zero", ["solve", "env1", "--res", "0"], "--res"),
        ("solve-res-neg", ["solve", "env1", "--res", "-2"], "--res"),
        ("solve-res-float", ["solve", "env1", "--res", "1.5"], "--res"),
        ("dataset-res-zero", ["dataset", "env1", "--res", "0"], "--res"),
        ("maps-res-zero", ["maps", "--res", "0"], "--res"),
        ("smp-threads-zero", ["train", "smp", "env1", "--agent", "evader", "--threads", "0"], "--threads"),
        ("smp-offset-neg", ["train", "smp", "env1", "--agent", "evader", "--offset-games", "-1"], "offset"),
        ("rl-eval-states-zero", ["rl-eval", "env1", "--policy", "A=c.safetensors", "--states", "0"], "--states"),
        ("distill-test-games-zero", DISTILL + ["--test-games", "0"], "test"),
        ("distill-epochs-neg", DISTILL + ["--epochs", "-1"], "epochs"),
    ):
        cases.append(err(f"num-cli-{key}", argv, want, files=scen(), binary=INITS))
    return cases


def malformed_cases() -> list[dict]:
    kinds = {"not-toml": "this is = = not toml\n", "empty": "", "binary-junk": "\u0001\u0002\u0003",
             "only-comment": "# nothing\n", "array-root": "[[x]]\na = 1\n", "dup-key": "a = 1\na = 2\n",
             "unterminated": 'name = "abc\n'}
    cases = []
    for key, text in kinds.items():
        cases.append(err(f"bad-map-{key}", ["maps", "m.toml"], "m.toml", files={"m.toml": text}))
        cases.append(err(f"bad-scenario-{key}", EVAL, "s.toml", files={"s.toml": text}))
        cases.append(err(f"bad-task-{key}", RL, "t.toml", files={"t.toml": text}))
    for what, argv, name in (("map", ["maps", "m.toml"], "m.toml"), ("scenario", EVAL, "s.toml"), ("task", RL, "t.toml")):
        cases.append(err(f"bad-{what}-latin1", argv, name, "UTF-8", binary={name: b64(b'name = "\xff\xfe"\n')}))
        cases.append(err(f"bad-{what}-utf16", argv, name, binary={name: b64('a = 1\n'.encode("utf-16"))}))
        cases.append(err(f"bad-{what}-is-folder", argv, name, files={f"{name}/x": ""}))
    return cases + _malformed_map_cases() + _malformed_scenario_cases() + _malformed_task_cases()


def _malformed_map_cases() -> list[dict]:
    cases = []
    fields = {
        "height-string": ('height = "3"\nwidth = 4\n', "'height'"), "height-float": ("height = 3.0\nwidth = 4\n", "'height'"),
        "height-bool": ("height = true\nwidth = 4\n", "'height'"), "height-zero": ("height = 0\nwidth = 4\n", "'height'"),
        "height-neg": ("height = -3\nwidth = 4\n", "'height'"), "height-nan": ("height = nan\nwidth = 4\n", "'height'"),
        "width-missing": ("height = 3\n", "'width'"), "height-missing": ("width = 3\n", "'height'"),
        "unknown-key": (MAP + "colour = 1\n", "'colour'"), "description-int": (MAP + "description = 5\n", "'description'"),
        "obstacles-string": ('height = 3\nwidth = 4\nobstacles = "x"\n', "'obstacles'"),
        "obstacles-table": ("height = 3\nwidth = 4\n[obstacles]\na = 1\n", "'obstacles'"),
        "polygon-short": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [2, 2]]]\n", "obstacles[0]"),
        "polygon-int": ("height = 3\nwidth = 4\nobstacles = [5]\n", "obstacles[0]"),
        "vertex-float": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2.5], [2, 2.5], [2, 1]]]\n", "obstacles[0][1]"),
        "vertex-bool": ("height = 3\nwidth = 4\nobstacles = [[[1, true], [1, 2], [2, 2], [2, 1]]]\n", "obstacles[0][0]"),
        "vertex-three": ("height = 3\nwidth = 4\nobstacles = [[[1, 1, 1], [1, 2], [2, 2], [2, 1]]]\n", "obstacles[0][0]"),
        "vertex-outside": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 9], [2, 9], [2, 1]]]\n", "outside the map"),
        "vertex-negative": ("height = 3\nwidth = 4\nobstacles = [[[-1, 1], [-1, 2], [2, 2], [2, 1]]]\n", "outside the map"),
        "vertex-huge": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 99999999999999999], [2, 2], [2, 1]]]\n",
                        "obstacles[0][1]"),
        "diagonal": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [2, 3], [2, 1]]]\n", "rectilinear"),
        "self-crossing": ("height = 4\nwidth = 4\nobstacles = [[[1, 1], [1, 3], [3, 3], [3, 2], [0, 2], [0, 1]]]\n",
                          "obstacles[0]"),
        "zero-area": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [1, 3], [1, 2]]]\n", "obstacles[0]"),
        "repeated-vertex": ("height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 1], [1, 2], [2, 2], [2, 1]]]\n",
                            "repeated vertex"),
        "overlap": ("height = 4\nwidth = 4\nobstacles = [[[1, 1], [1, 3], [3, 3], [3, 1]], "
                    "[[2, 2], [2, 4], [4, 4], [4, 2]]]\n", "overlaps"),
        "same-twice": ("height = 4\nwidth = 4\nobstacles = [[[1, 1], [1, 3], [3, 3], [3, 1]], "
                       "[[1, 1], [1, 3], [3, 3], [3, 1]]]\n", "overlaps"),
        "nested": ("height = 6\nwidth = 6\nobstacles = [[[1, 1], [1, 5], [5, 5], [5, 1]], "
                   "[[2, 2], [2, 3], [3, 3], [3, 2]]]\n", "overlaps"),
        "all-blocked": ("height = 2\nwidth = 2\nobstacles = [[[0, 0], [0, 2], [2, 2], [2, 0]]]\n", "no free cell"),
    }
    for key, (text, want) in fields.items():
        cases.append(err(f"bad-map-{key}", ["maps", "m.toml"], "m.toml", want, files={"m.toml": text}))
    cases.append(err("bad-map-via-scenario", EVAL, "s.toml", "'height'",
                     files={**scen(base=SCEN.replace('"env1"', '"m.toml"')), "m.toml": 'height = "x"\nwidth = 3\n'}))
    return cases


def _malformed_scenario_cases() -> list[dict]:
    cases = []
    sfields = {
        "unknown-key": ("colour = 1\n", "'colour'"), "map-missing": ("", "'map'"),
        "evader-int": ("", "'evader'"), "evader-list": ("", "'evader'"), "evader-no-kind": ("", "'evader'"),
        "evader-kind-int": ("", "'evader'"), "evader-kind-unknown": ("", "evil"),
        "pursuer-missing": ("", "[pursuer]"), "initial-list": ("", "'initial'"), "output-int": ("", "'output'"),
        "thesis-string": ("", "'thesis'"), "output-unknown": ("", "'output.dir'"),
        "output-trajectories-int": ("", "'output.trajectories'"), "initial-unknown": ("", "'initial.colour'"),
        "confusion-negative": ("", "'thesis.confusion'"), "dmp-param-unknown": ("", "'evil'"),
        "random-seed-string": ("", "seed"), "loop-not-list": ("", "loop"), "loop-open": ("", "loop"),
        "loop-for-pursuer": ("", "loop"), "loop-in-obstacle": ("", "loop"),
    }
    body = {
        "map-missing": SCEN.replace('map = "env1"\n', ""),
        "evader-int": SCEN.replace('[evader]\nkind = "dmp"\n', "evader = 5\n"),
        "evader-list": SCEN.replace('[evader]\nkind = "dmp"\n', "evader = [1]\n"),
        "evader-no-kind": SCEN.replace('[evader]\nkind = "dmp"\n', "[evader]\nx = 1\n"),
        "evader-kind-int": SCEN.replace('[evader]\nkind = "dmp"\n', "[evader]\nkind = 3\n"),
        "evader-kind-unknown": SCEN.replace('[evader]\nkind = "dmp"\n', '[evader]\nkind = "evil"\n'),
        "pursuer-missing": SCEN.replace('[pursuer]\nkind = "dmp"\n', ""),
        "initial-list": "initial = [1]\n" + SCEN, "output-int": "output = 1\n" + SCEN, "thesis-string": 'thesis = "x"\n' + SCEN,
        "output-unknown": SCEN + '[output]\ndir = "/tmp"\n', "output-trajectories-int": SCEN + "[output]\ntrajectories = 1\n",
        "initial-unknown": SCEN + "[initial]\ncolour = 1\n", "confusion-negative": SCEN + "[thesis]\nconfusion = [1, -2, 3, 4]\n",
        "dmp-param-unknown": SCEN.replace('[pursuer]\nkind = "dmp"\n', '[pursuer]\nkind = "dmp"\nevil = 1\n'),
        "random-seed-string": SCEN.replace('[pursuer]\nkind = "dmp"\n', '[pursuer]\nkind = "random"\nseed = "x"\n'),
        "loop-not-list": SCEN.replace('[evader]\nkind = "dmp"\n', '[evader]\nkind = "loop"\nloop = 5\n'),
        "loop-open": SCEN.replace('[evader]\nkind = "dmp"\n', '[evader]\nkind = "loop"\nloop = [[1, 1], [1, 2], [1, 3]]\n'),
        "loop-for-pursuer": SCEN.replace('[pursuer]\nkind = "dmp"\n', '[pursuer]\nkind = "loop"\nloop = [[0, 0], [0, 1], '
                                         "[1, 1], [1, 0]]\n"),
        "loop-in-obstacle": SCEN.replace('[evader]\nkind = "dmp"\n', '[evader]\nkind = "loop"\nloop = [[2, 2], [2, 3], '
                                         "[3, 3], [3, 2]]\n"),
    }
    for key, (top, want) in sfields.items():
        cases.append(err(f"bad-scenario-{key}", EVAL, "s.toml", want, files={"s.toml": top + body.get(key, SCEN)}))
    return cases


def _malformed_task_cases() -> list[dict]:
    cases = []
    tfields = {
        "unknown-key": ({}, "colour = 1\n", "'colour'"),
        "map-missing": ({'map = "env1"\n': ""}, "", "'map'"),
        "cap-missing": ({"cap = 33\n": ""}, "", "'cap'"),
        "cap-string": ({"cap = 33": 'cap = "33"'}, "", "'cap'"),
        "cap-zero": ({"cap = 33": "cap = 0"}, "", "'cap'"),
        "res-string": ({"res = 1": 'res = "1"'}, "", "'res'"),
        "res-zero": ({"res = 1": "res = 0"}, "", "'res'"),
        "loop-missing": ({"loop = [": "loopx = ["}, "", "loop"),
        "loop-string": ({"loop = [[1, 1]": 'loop = "x"\nold = [[1, 1]'}, "", "loop"),
        "s0-missing": ({"s0 = [1.5, 1.5, 0.5, 0.5]\n": ""}, "", "'s0'"),
        "s0-strings": ({"s0 = [1.5, 1.5, 0.5, 0.5]": 's0 = ["a", "b", "c", "d"]'}, "", "'s0'"),
        "s0-nan": ({"s0 = [1.5, 1.5, 0.5, 0.5]": "s0 = [nan, 1.5, 0.5, 0.5]"}, "", "'s0'"),
        "s0-three": ({"s0 = [1.5, 1.5, 0.5, 0.5]": "s0 = [1.5, 1.5, 0.5]"}, "", "'s0'"),
        "s0-off-loop": ({"s0 = [1.5, 1.5, 0.5, 0.5]": "s0 = [0.5, 0.5, 1.5, 1.5]"}, "", "'s0[0]'"),
        "s0-pursuer-in-obstacle": ({"s0 = [1.5, 1.5, 0.5, 0.5]": "s0 = [1.5, 1.5, 2.5, 3.5]"}, "", "'s0[0]'"),
        "test-states-ragged": ({"test_states = [[1.5, 1.5, 0.5, 0.5],": "test_states = [[1.5, 1.5, 0.5],"}, "",
                               "test_states"),
        "test-states-empty": ({"test_states = [[1.5, 1.5, 0.5, 0.5], [1.5, 5.5, 1.5, 3.5], [1.5, 7.5, 0.5, 9.5],\n"
                               "               [3.5, 7.5, 4.5, 9.5], [3.5, 4.5, 4.5, 2.5], [3.5, 1.5, 3.5, 5.5]]":
                               "test_states = []"}, "", "test_states"),
        "handpicked-string": ({"handpicked_states = [": 'handpicked_states = "x"\nold = ['}, "", "handpicked_states"),
        "generalized-string": ({"[generalized]\n": ""}, 'generalized = "x"\n', "generalized"),
        "evaluation-int": ({"[evaluation]\n": "[evaluationx]\n"}, "evaluation = 5\n", "evaluation"),
        "positions-evil": ({'positions = "continuous"': 'positions = "evil"'}, "", "generalized.positions"),
        "max-distance-nan": ({"max_distance = 1.0": "max_distance = nan"}, "", "max_distance"),
        "max-distance-inf": ({"max_distance = 1.0": "max_distance = inf"}, "", "max_distance"),
        "max-distance-neg": ({"max_distance = 1.0": "max_distance = -1.0"}, "", "max_distance"),
        "eval-seed-neg": ({"seed = 2021": "seed = -1"}, "", "seed"),
        "hyper-missing": ({"episodes = 12000\n": ""}, "", "episodes"),
        "hyper-unknown": ({"episodes = 12000\n": "episodes = 12000\ncolour = 1\n"}, "", "hyperparameters.colour"),
        "hyper-alpha-nan": ({"alpha = 0.0005": "alpha = nan"}, "", "'alpha'"),
        "hyper-gamma-string": ({"gamma = 0.99": 'gamma = "x"'}, "", "gamma"),
        "hyper-episodes-bool": ({"episodes = 12000": "episodes = true"}, "", "episodes"),
        "hyper-table-int": ({"[hyperparameters]\n": "[hyperx]\n"}, "hyperparameters = 5\n", "hyperparameters"),
        "loop-diagonal": ({"loop = [[1, 1], [2, 1]": "loop = [[1, 1], [2, 2]"}, "", "loop"),
    }
    for key, (rep, top, want) in tfields.items():
        cases.append(err(f"bad-task-{key}", RL, "t.toml", want, files={"t.toml": top + task(rep)["t.toml"]}))
    return cases


def cli_cases() -> list[dict]:
    return [
        err("cli-unknown-map", ["solve", "env9"], "unknown map 'env9'"),
        err("cli-unknown-map-file", ["solve", "nope.toml"], "not found"),
        err("cli-unknown-task", ["train", "rl", "env9"], "unknown RL task"),
        err("cli-unknown-command", ["frobnicate"], "invalid choice"),
        err("cli-no-command-train", ["train"], "train"),
        err("cli-unknown-trainer", ["train", "evil", "env1"], "invalid choice"),
        err("cli-res-word", ["solve", "env1", "--res", "abc"], "--res"),
        err("cli-res-empty", ["solve", "env1", "--res", ""], "--res"),
        err("cli-rule-unknown", ["solve", "env1", "--rule", "evil"], "--rule"),
        err("cli-preset-unknown-rl", ["train", "rl", "env1", "--preset", "evil"], "--preset"),
        err("cli-preset-unknown-smp", ["train", "smp", "env1", "--agent", "evader", "--preset", "evil"], "--preset"),
        err("cli-preset-unknown-distill", ["train", "distill", "env1", "--preset", "evil"], "--preset"),
        err("cli-force-unknown", ["reproduce", "--quick", "--force", "evil"], "evil"),
        err("cli-quick-and-full", ["reproduce", "--quick", "--full"], "--full"),
        err("cli-reproduce-unknown-map", ["reproduce", "--quick", "--maps", "env9"], "env9"),
        err("cli-reproduce-jobs-zero", ["reproduce", "--quick", "--jobs", "0"], "jobs"),
        err("cli-smp-no-agent", ["train", "smp", "env1"], "--agent"),
        err("cli-smp-agent-evil", ["train", "smp", "env1", "--agent", "evil"], "agent"),
        err("cli-smp-fit-evil", ["train", "smp", "env1", "--agent", "evader", "--fit", "evil"], "fit"),
        err("cli-smp-data-missing", ["train", "smp", "env1", "--agent", "evader", "--data", "none.npz"], "none.npz"),
        err("cli-smp-data-other-map", ["train", "smp", "env2", "--agent", "evader", "--epochs", "1", "--data",
                                       "runs/datasets/env1/res1/evader.npz"], "evader.npz", setup=[["dataset", "env1"]]),
        err("cli-rl-algo-evil", ["train", "rl", "env1", "--algo", "evil"], "algo"),
        err("cli-rl-states-evil", ["train", "rl", "env1", "--states", "evil"], "states"),
        err("cli-rl-smp-missing", ["train", "rl", "env1", "--algo", "irmp", "--smp", "none.safetensors", "--episodes",
                                   "12"], "none.safetensors"),
        err("cli-rl-eval-policy-no-equals", ["rl-eval", "env1", "--policy", "x.safetensors"], "--policy"),
        err("cli-rl-eval-policy-missing", ["rl-eval", "env1", "--policy", "A=none.safetensors"], "none.safetensors"),
        err("cli-rl-eval-no-policy", ["rl-eval", "env1"], "--policy"),
        err("cli-exploit-spec-bad-json", ["exploit", "env1", "--evader", "{nope", "--pursuer", "dmp"], "--evader"),
        err("cli-exploit-spec-unknown", ["exploit", "env1", "--evader", "evil", "--pursuer", "dmp"], "evil"),
        err("cli-exploit-spec-list", ["exploit", "env1", "--evader", "[1]", "--pursuer", "dmp"], "--evader"),
        err("cli-exploit-no-policies", ["exploit", "env1"], "--evader"),
        err("cli-watch-human-save", ["watch", "env1", "--evader", "human", "--save", "g.gif"], "human"),
        err("cli-watch-save-suffix", ["watch", "env1", "--horizon", "2", "--save", "g.txt"], "g.txt"),
        err("cli-watch-spec-bad-json", ["watch", "env1", "--evader", "{x", "--save", "g.gif"], "--evader"),
        err("cli-watch-game-on-map", ["watch", "env1", "--game", "3", "--save", "g.gif"], "--game"),
        err("cli-evaluate-none", ["evaluate"], "SCENARIO"),
        err("cli-evaluate-missing", ["evaluate", "none.toml"], "not found"),
        err("cli-evaluate-set-no-equals", EVAL + ["--set", "games"], "KEY=VALUE", files=scen()),
        err("cli-evaluate-set-unknown", EVAL + ["--set", "colour=1"], "'colour'", files=scen()),
        err("cli-evaluate-set-table", EVAL + ["--set", "evader=5"], "evader", files=scen()),
        err("cli-evaluate-set-dotted-through-value", EVAL + ["--set", "games.x=1"], "games", files=scen()),
        err("cli-bench-unknown", ["bench", "evil"], "evil"),
        err("cli-max-memory-after-command", ["solve", "env1", "--max-memory", "8G"], "--max-memory"),
        err("cli-maps-one-bad", ["maps", "env1", "m.toml"], "m.toml", files={"m.toml": "x"}),
        err("cli-dataset-unknown-map", ["dataset", "env9"], "env9"),
        err("cli-distill-unknown-map", ["train", "distill", "env9"], "env9"),
        err("cli-distill-resume-nothing", DISTILL + ["--resume"], "nothing to resume"),
        err("cli-distill-resume-overwrite", DISTILL + ["--resume", "--overwrite"], "--overwrite"),
        err("cli-selfplay-removed", ["train", "selfplay", "env1"], "invalid choice"),
    ]


def edge_cases() -> list[dict]:
    one = "height = 1\nwidth = 1\n"
    corridor = "height = 1\nwidth = 6\n"
    bend = "height = 2\nwidth = 2\nobstacles = [[[0, 1], [0, 2], [1, 2], [1, 1]]]\n"
    ring = "height = 3\nwidth = 3\nobstacles = [[[1, 1], [1, 2], [2, 2], [2, 1]]]\n"
    uni = 'description = "Karte mit Umlauten: äöü, 障碍物, 🙂"\n' + MAP
    s_on = 'map = "m.toml"\ngames = 1\nhorizon = 1\n[evader]\nkind = "dmp"\n[pursuer]\nkind = "dmp"\n'
    cases = [
        ok("edge-solve-1x1", ["solve", "m.toml", "--json"], '"free_cells": 1', files={"m.toml": one}),
        ok("edge-solve-1x1-res3", ["solve", "m.toml", "--res", "3", "--json"], '"free_cells": 9', files={"m.toml": one}),
        ok("edge-solve-corridor", ["solve", "m.toml", "--json"], '"free_cells": 6', files={"m.toml": corridor}),
        ok("edge-solve-corridor-interior", ["solve", "m.toml", "--rule", "interior", "--json"], '"free_cells": 6',
           files={"m.toml": corridor}),
        ok("edge-solve-bend", ["solve", "m.toml", "--json"], '"free_cells": 3', files={"m.toml": bend}),
        ok("edge-solve-ring-no-stay", ["solve", "m.toml", "--no-pursuer-stay", "--json"], '"free_cells": 8',
           files={"m.toml": ring}),
        ok("edge-solve-export", ["solve", "m.toml", "--export", "e.npz"], "m", files={"m.toml": ring}, outputs=["e.npz"]),
        ok("edge-maps-1x1", ["maps", "m.toml"], "m", files={"m.toml": one}),
        ok("edge-maps-json", ["maps", "m.toml", "--json"], '"name": "m"', files={"m.toml": one}),
        ok("edge-maps-unicode-description", ["maps", "m.toml", "--json"], "m", files={"m.toml": uni}),
        ok("edge-maps-unicode-file-name", ["maps", "kärte.toml", "--json"], "k-rte", files={"kärte.toml": MAP}),
        ok("edge-maps-closing-vertex", ["maps", "m.toml"], "m", files={
            "m.toml": "height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [2, 2], [2, 1], [1, 1]]]\n"}),
        ok("edge-maps-touching", ["maps", "m.toml"], "m", files={
            "m.toml": "height = 3\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [2, 2], [2, 1]], [[1, 2], [1, 3], [2, 3], "
                      "[2, 2]]]\n"}),
        ok("edge-maps-corner-touch", ["maps", "m.toml"], "m", files={
            "m.toml": "height = 4\nwidth = 4\nobstacles = [[[1, 1], [1, 2], [2, 2], [2, 1]], [[2, 2], [2, 3], [3, 3], "
                      "[3, 2]]]\n"}),
        ok("edge-maps-obstacle-on-border", ["maps", "m.toml"], "m", files={
            "m.toml": "height = 3\nwidth = 4\nobstacles = [[[0, 0], [0, 4], [1, 4], [1, 0]]]\n"}),
        ok("edge-maps-empty-obstacles", ["maps", "m.toml"], "m", files={"m.toml": MAP.split("obstacles")[0] + "obstacles = []\n"}),
        ok("edge-maps-all-builtin", ["maps", "--json"], "env4"),
        ok("edge-evaluate-games-1-horizon-1", EVAL.copy(), "", files={"s.toml": s_on, "m.toml": ring},
           outputs=["rep/report.json"]),
        ok("edge-evaluate-1x1", EVAL.copy(), "", files={"s.toml": s_on, "m.toml": one}, outputs=["rep/report.json"]),
        ok("edge-evaluate-corridor-random", EVAL.copy(), "", files={
            "s.toml": s_on.replace('kind = "dmp"\n[pursuer]', 'kind = "random"\n[pursuer]'), "m.toml": corridor},
           outputs=["rep/report.json"]),
        ok("edge-evaluate-thesis-games", EVAL.copy(), "", files={"s.toml": s_on.replace("games = 1", 'games = "thesis"'),
                                                                 "m.toml": ring}, outputs=["rep/report.json"]),
        ok("edge-evaluate-list-state", EVAL.copy(), "", files={
            "s.toml": SCEN.replace("games = 3\n", "") + '[initial]\nmode = "list"\nstates = [[1.5, 1.5, 0.5, 0.5]]\n'},
           outputs=["rep/report.json"]),
        ok("edge-evaluate-csv-header", EVAL.copy(), "", files={
            "s.toml": SCEN.replace("games = 3\n", "") + '[initial]\nmode = "file"\nfile = "s.csv"\n',
            "s.csv": "e_y,e_x,p_y,p_x\n1.5,1.5,0.5,0.5\n"},
           outputs=["rep/report.json"]),
        ok("edge-evaluate-distance-0", EVAL.copy(), "", files=scen(extra_end='[initial]\nmode = "distance"\ndistance = 1500\n'),
           outputs=["rep/report.json"]),
        ok("edge-evaluate-unicode-name-from-stem", ["evaluate", "szenario-ä.toml", "--no-plots"], "",
           files={"szenario-ä.toml": SCEN}, outputs=["runs/evaluate/szenario--/report.json"]),
        ok("edge-evaluate-unicode-description", EVAL.copy(), "", files=scen('description = "Wettkampf äöü 🙂"\n'),
           outputs=["rep/report.json"]),
        ok("edge-evaluate-unicode-folder", ["evaluate", "ordner-ü/s.toml", "--no-plots", "--out", "rep"], "",
           files={"ordner-ü/s.toml": SCEN}, outputs=["rep/report.json"]),
        ok("edge-evaluate-json", EVAL + ["--json"], '"confusion"', files=scen()),
        ok("edge-exploit-horizon-1", ["exploit", "m.toml", "--evader", "dmp", "--pursuer", "dmp", "--horizon", "1",
                                      "--no-plots", "--out", "x"], "", files={"m.toml": ring}),
        ok("edge-exploit-1x1", ["exploit", "m.toml", "--evader", "random", "--pursuer", "dmp", "--no-plots", "--out", "x"],
           "", files={"m.toml": one}),
        ok("edge-watch-1x1", ["watch", "m.toml", "--save", "g.gif", "--horizon", "1", "--size", "16"], "",
           files={"m.toml": one}, outputs=["g.gif"]),
        ok("edge-watch-corridor-state", ["watch", "m.toml", "--state", "0.5", "0.5", "0.5", "5.5", "--save", "g.gif",
                                         "--horizon", "3"], "", files={"m.toml": corridor}, outputs=["g.gif"]),
        ok("edge-watch-scenario-game", ["watch", "s.toml", "--game", "2", "--save", "g.gif"], "", files=scen(),
           outputs=["g.gif"]),
        ok("edge-dataset-ring", ["dataset", "m.toml", "--out", "d", "--json"], "", files={"m.toml": ring}),
        ok("edge-smp-ring-1-epoch", ["train", "smp", "m.toml", "--agent", "pursuer", "--epochs", "1", "--out", "o",
                                     "--json"], "", files={"m.toml": ring}, outputs=["o/m/res1/pursuer.safetensors"]),
        ok("edge-rl-task-12-episodes", RL.copy(), "done", files=task(), outputs=["r/best.safetensors"]),
        ok("edge-rl-task-unicode-stem", ["train", "rl", "aufgabe-ü.toml", "--episodes", "12", "--no-progress"], "done",
           files={"aufgabe-ü.toml": TASK}),
        ok("edge-solve-twice-cached", ["solve", "m.toml"], "m", files={"m.toml": ring}, setup=[["solve", "m.toml"]]),
    ]
    return cases


#: Cases that fail on files outside this corpus' fixes: case id -> the file and what it lacks.
XFAIL: dict[str, str] = {}
#: Known failures that crash the process running them (not run).
SKIP: dict[str, str] = {}


def main() -> None:
    ck = checkpoints()
    INITS.update({"p.safetensors": b64(ck["pursuer-env1"]), "e.safetensors": b64(ck["evader-env1"]),
                  "c.safetensors": b64(ck["pursuer-env1"])})
    write("paths", "path-safety", "Names that could become paths, and paths in files and options.", path_cases())
    write("code", "code-execution", "Scenario files are data: code runs only with --allow-python.", code_cases())
    write("sizes", "size-guards", "Requests past a named limit are refused before anything is allocated.", size_cases())
    write("checkpoints", "checkpoints", "Corrupt, foreign and tampered checkpoints (tiny 4-unit networks).",
          checkpoint_cases(ck))
    write("state", "run-state", "Tampered training state and run folders of a 12-episode RL run.", state_cases())
    write("numbers", "numbers", "Non-finite and ill-typed numbers in files, --set and options.", number_cases())
    write("malformed", "malformed-files", "Files that are not TOML or UTF-8, wrong types, unknown keys, missing fields.",
          malformed_cases())
    write("cli", "cli-misuse", "Unknown names, bad option values, conflicting flags.", cli_cases())
    write("edge", "valid-edge", "Valid edge inputs, answered correctly.", edge_cases())


if __name__ == "__main__":
    main()
