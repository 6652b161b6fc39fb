"""The plugin registry and ``hamcheck plugins``.

Third-party discovery is tested through real entry points: each test writes a fake installed
distribution (``NAME-VERSION.dist-info`` with METADATA and entry_points.txt, plus its modules)
into ``tmp_path`` and puts that folder on the path, exactly where an installer would leave one.
"""

from __future__ import annotations

import json
import os
import re
import sys
import textwrap

import pytest

from conftest import SRC, run_hamcheck, run_python
from hamcheck import registry
from hamcheck.errors import InputError, RegistryError
from hamcheck.registry import Registry

HEAVY = ("torch", "jax", "mujoco", "pinocchio")

FAKEGEN = textwrap.dedent("""
    class FakeGenerator:
        @classmethod
        def load(cls, arm, checkpoint=None, **options):
            return cls()

        def sample(self, request, guidance):
            raise NotImplementedError
""")


def make_dist(root, name, version, entry_points, modules=None):
    """Write an installed-looking distribution into ``root``: dist-info folder plus modules."""
    info = root / f"{name}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    lines = []
    for group, names in entry_points.items():
        lines.append(f"[{group}]")
        lines += [f"{entry} = {target}" for entry, target in names.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    for module, source in (modules or {}).items():
        (root / f"{module}.py").write_text(textwrap.dedent(source))
    return root


@pytest.fixture
def fakeplug(tmp_path):
    """``fakeplug==1.2``: a working generator ``fakegen`` and one, ``broken``, that raises."""
    return make_dist(
        tmp_path,
        "fakeplug",
        "1.2",
        {
            "hamcheck.generators": {
                "fakegen": "fakeplug_mod:FakeGenerator",
                "broken": "fakeplug_broken:Thing",
            },
            "hamcheck.metrics": {"fake-metric": "fakeplug_mod:fake_metric"},
        },
        {
            "fakeplug_mod": FAKEGEN + "\n\ndef fake_metric(pred, ref):\n    return 0.0\n",
            "fakeplug_broken": 'raise RuntimeError("boom: no licence\\nsecond line")\n',
        },
    )


@pytest.fixture
def clashplug(tmp_path):
    """``clashplug==0.3`` registers the built-in oracle name ``mujoco``."""
    return make_dist(
        tmp_path,
        "clashplug",
        "0.3",
        {"hamcheck.oracles": {"mujoco": "clashplug_mod:Oracle"}},
        {"clashplug_mod": "class Oracle:\n    pass\n"},
    )


def plugin_env(*roots, disabled=""):
    return {
        "PYTHONPATH": os.pathsep.join([str(SRC), *map(str, roots)]),
        "HAMCHECK_DISABLE_PLUGINS": disabled,
    }


@pytest.fixture
def in_process_plugins(plugin_roots):
    """Make fake distributions (and no installed one) visible to this process; forget their
    modules afterwards."""
    roots = []

    def add(root):
        roots.append(str(plugin_roots(root)))

    yield add
    for name, module in list(sys.modules.items()):
        if str(getattr(module, "__file__", None) or "").startswith(tuple(roots)):
            del sys.modules[name]


# -- import hygiene ----------------------------------------------------------------------------

REPORT = """
import json, sys
heavy = sorted(m for m in sys.modules if m.split(".")[0] in {heavy!r})
targets = sorted(m for m in sys.modules
                 if m.startswith(("hamcheck.oracles", "hamcheck.metrics", "hamcheck.generators",
                                  "hamcheck.guidance", "fakeplug")))
print("REPORT:" + json.dumps({{"heavy": heavy, "targets": targets}}))
"""


def _report(proc):
    assert proc.returncode == 0, proc.stderr
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("REPORT:")][-1]
    return json.loads(line.removeprefix("REPORT:"))


def test_listing_builtins_imports_nothing(fakeplug):
    code = (
        "from hamcheck import registry\n"
        "entries = registry.all_entries()\n"
        "names = registry.oracles.names() + registry.metrics.names()\n"
        "print('ENTRIES:' + __import__('json').dumps([e.as_dict() for e in entries]))\n"
    ) + REPORT.format(heavy=HEAVY)
    proc = run_python(code, env=plugin_env(fakeplug))
    report = _report(proc)
    assert report == {"heavy": [], "targets": []}

    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("ENTRIES:"))
    entries = {(e["kind"], e["name"]): e for e in json.loads(line.removeprefix("ENTRIES:"))}
    assert entries["oracles", "mujoco"]["target"] == "hamcheck.oracles.mujoco:MujocoOracle"
    assert entries["oracles", "pinocchio"]["target"] == (
        "hamcheck.oracles.pinocchio:PinocchioHamiltonian"
    )
    # The built-in metrics are the catalog's Metric objects, listed without importing it.
    assert entries["metrics", "hamres-robust"]["target"] == "hamcheck.metrics.catalog:HAMRES_ROBUST"
    for name in ("rmse", "nmse", "hamres", "hamres-oracle", "power-residual", "authors"):
        assert entries["metrics", name] == {
            "kind": "metrics",
            "name": name,
            "origin": "builtin",
            "target": f"hamcheck.metrics.catalog:{name.upper().replace('-', '_')}",
            "problem": None,
        }
    assert entries["generators", "fakegen"]["origin"] == "fakeplug==1.2"


@pytest.mark.parametrize("argv", [["--help"], ["plugins"], ["plugins", "--json"]])
def test_cli_imports_nothing_heavy(argv, fakeplug):
    code = (
        "from hamcheck.cli.main import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as exc:\n"
        "    assert exc.code in (0, None), exc.code\n"
    ) + REPORT.format(heavy=HEAVY)
    report = _report(run_python(code, env=plugin_env(fakeplug)))
    assert report == {"heavy": [], "targets": []}


# -- hamcheck plugins ---------------------------------------------------------------------------


def test_plugins_table_shows_kind_name_origin(fakeplug):
    proc = run_hamcheck("plugins", env=plugin_env(fakeplug))
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines() if line.strip()]
    assert rows[0] == ["KIND", "NAME", "ORIGIN", "TARGET"]
    assert ["generators", "fakegen", "fakeplug==1.2", "fakeplug_mod:FakeGenerator"] in rows
    assert ["metrics", "fake-metric", "fakeplug==1.2", "fakeplug_mod:fake_metric"] in rows
    assert ["oracles", "mujoco", "builtin", "hamcheck.oracles.mujoco:MujocoOracle"] in rows
    # Aligned: every row starts its ORIGIN column at the same offset.
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    offsets = {
        line.index(row[2], len(row[0]) + len(row[1])) for line, row in zip(lines, rows, strict=True)
    }
    assert len(offsets) == 1


def test_plugins_json_and_filters(fakeplug):
    proc = run_hamcheck("plugins", "--json", "--kind", "generators", env=plugin_env(fakeplug))
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["plugins_disabled"] is False
    third_party = [e for e in data["entries"] if e["origin"] != "builtin"]
    assert sorted(e["name"] for e in third_party) == ["broken", "fakegen"]
    assert {e["origin"] for e in third_party} == {"fakeplug==1.2"}
    assert {e["name"] for e in data["entries"]} - {"broken", "fakegen"} <= set(
        registry.BUILTIN_GENERATORS
    )

    proc = run_hamcheck("plugins", "--json", "fakegen", "rmse", env=plugin_env(fakeplug))
    assert [e["name"] for e in json.loads(proc.stdout)["entries"]] == ["fakegen", "rmse"]


def test_disable_plugins_hides_third_party(fakeplug):
    proc = run_hamcheck("plugins", "--json", env=plugin_env(fakeplug, disabled="1"))
    data = json.loads(proc.stdout)
    assert data["plugins_disabled"] is True
    assert {e["origin"] for e in data["entries"]} == {"builtin"}

    code = "from hamcheck import registry\nregistry.get('generators', 'fakegen')\n"
    proc = run_python(code, env=plugin_env(fakeplug, disabled="1"))
    assert proc.returncode != 0
    assert "RegistryError: unknown generator 'fakegen'" in proc.stderr
    assert "HAMCHECK_DISABLE_PLUGINS is set" in proc.stderr


def test_check_broken_plugin_exits_2_with_one_line(fakeplug):
    proc = run_hamcheck("plugins", "--check", "broken", env=plugin_env(fakeplug))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    [line] = proc.stderr.strip().splitlines()
    assert line.startswith("hamcheck: error: generator 'broken' (plugin from fakeplug==1.2)")
    assert "'fakeplug_broken:Thing'" in line
    assert "RuntimeError: boom: no licence second line" in line
    assert "failed" in proc.stdout  # the table still shows which row failed

    ok = run_hamcheck("plugins", "--check", "fakegen", env=plugin_env(fakeplug))
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.split("\n")[1].split()[-1] == "ok"


def test_unknown_name_through_cli_exits_2_with_did_you_mean(fakeplug):
    proc = run_hamcheck("plugins", "fakegne", env=plugin_env(fakeplug))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    [line] = proc.stderr.strip().splitlines()
    assert "unknown name 'fakegne'; did you mean 'fakegen'?" in line

    proc = run_hamcheck("plugins", "--kind", "metrics", "hamress", env=plugin_env(fakeplug))
    assert proc.returncode == 2
    [line] = proc.stderr.strip().splitlines()
    assert line.startswith("hamcheck: error: unknown metric 'hamress'; did you mean 'hamres'?")
    assert (
        "Known: authors, energy-drift, fake-metric, hamres, hamres-oracle, hamres-oracle-raw, "
        "hamres-robust, nmse, power-residual, rmse" in line
    )


def test_clash_with_builtin_is_listed_and_refused(clashplug):
    proc = run_hamcheck("plugins", env=plugin_env(clashplug))
    assert proc.returncode == 0, proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines()]
    assert ["oracles", "mujoco", "(!)", "builtin", "hamcheck.oracles.mujoco:MujocoOracle"] in rows
    assert ["oracles", "mujoco", "(!)", "clashplug==0.3", "clashplug_mod:Oracle"] in rows
    problem = next(line for line in proc.stdout.splitlines() if "registered more than once" in line)
    assert "builtin (hamcheck.oracles.mujoco:MujocoOracle)" in problem
    assert "clashplug==0.3 (clashplug_mod:Oracle)" in problem

    entries = json.loads(run_hamcheck("plugins", "--json", env=plugin_env(clashplug)).stdout)
    clashing = [e for e in entries["entries"] if e["name"] == "mujoco"]
    assert len(clashing) == 2 and all("clashplug==0.3" in e["problem"] for e in clashing)

    code = (
        "from hamcheck import registry\n"
        "try:\n"
        "    registry.get('oracles', 'mujoco')\n"
        "except registry.RegistryError as exc:\n"
        "    print(exc)\n"
        "import sys\n"
        "print('clashplug_mod' in sys.modules)\n"
    )
    proc = run_python(code, env=plugin_env(clashplug))
    message, imported = proc.stdout.strip().splitlines()
    assert message.startswith("oracle name 'mujoco' is registered more than once")
    assert "clashplug==0.3" in message and "builtin" in message
    assert imported == "False"

    # Turning plugins off resolves the clash in favour of the built-in.
    proc = run_hamcheck("plugins", "--json", env=plugin_env(clashplug, disabled="1"))
    assert [e["origin"] for e in json.loads(proc.stdout)["entries"] if e["name"] == "mujoco"] == [
        "builtin"
    ]


def test_get_loads_plugin_through_module_api(fakeplug):
    code = (
        "import sys\n"
        "from hamcheck import registry\n"
        "assert 'fakeplug_mod' not in sys.modules\n"
        "gen = registry.get('generators', 'fakegen')\n"
        "assert registry.generators.get('fakegen') is gen\n"
        "print(gen.__module__, gen.__name__, type(gen.load('2dof')).__name__)\n"
    )
    proc = run_python(code, env=plugin_env(fakeplug))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["fakeplug_mod", "FakeGenerator", "FakeGenerator"]


# -- Registry in this process ------------------------------------------------------------------


def test_discovery_in_process_and_caching(tmp_path, in_process_plugins):
    in_process_plugins(make_dist(tmp_path, "fakeplug", "1.2", {"hamcheck.generators": {
        "fakegen": "fakeplug_inproc:FakeGenerator"}}, {"fakeplug_inproc": FAKEGEN}))  # fmt: skip
    generators = Registry("generators")
    [entry] = generators.entries()
    assert (entry.name, entry.kind, entry.origin) == ("fakegen", "generators", "fakeplug==1.2")
    assert "fakeplug_inproc" not in sys.modules  # listing imported nothing
    gen = generators.get("fakegen")
    assert gen.__name__ == "FakeGenerator" and generators.get("fakegen") is gen
    assert "fakegen" in generators and generators.names() == ["fakegen"]


def test_two_distributions_clash_names_both(tmp_path, in_process_plugins):
    for name, version in (("alpha", "1.0"), ("beta", "2.0")):
        root = tmp_path / name
        make_dist(
            root,
            name,
            version,
            {"hamcheck.guidance": {"twin": f"{name}_guide:Guide", f"{name}-only": "json:dumps"}},
        )
        in_process_plugins(root)
    guidance = Registry("guidance")
    with pytest.raises(RegistryError) as info:
        guidance.get("twin")
    message = str(info.value)
    assert "alpha==1.0 (alpha_guide:Guide)" in message and "beta==2.0 (beta_guide:Guide)" in message
    assert "\n" not in message
    # The clash spoils only its own name.
    assert guidance.get("alpha-only") is json.dumps
    problems = {e.origin: e.problem for e in guidance.entries() if e.name == "twin"}
    assert set(problems) == {"alpha==1.0", "beta==2.0"} and all(problems.values())


def test_same_target_from_a_distribution_is_not_a_clash(tmp_path, in_process_plugins):
    in_process_plugins(
        make_dist(tmp_path, "hamcheck_twin", "0.1", {"hamcheck.metrics": {"dumps": "json:dumps"}})
    )
    metrics = Registry("metrics", {"dumps": "json:dumps"})
    assert [(e.origin, e.problem) for e in metrics.entries()] == [("builtin", None)]
    assert metrics.get("dumps") is json.dumps


def test_builtins_are_lazy(tmp_path, monkeypatch):
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    (tmp_path / "lazy_builtin_mod.py").write_text("VALUE = object()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "lazy_builtin_mod", raising=False)
    oracles = Registry("oracles", {"lazy": "lazy_builtin_mod:VALUE"})
    assert [e.target for e in oracles.entries()] == ["lazy_builtin_mod:VALUE"]
    assert "lazy_builtin_mod" not in sys.modules
    value = oracles.get("lazy")
    assert sys.modules["lazy_builtin_mod"].VALUE is value


def test_unknown_name_did_you_mean(monkeypatch):
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    with pytest.raises(RegistryError) as info:
        registry.get("metrics", "hamress")
    message = str(info.value)
    assert message.startswith("unknown metric 'hamress'; did you mean 'hamres'?")
    assert (
        "Known: authors, energy-drift, hamres, hamres-oracle, hamres-oracle-raw, "
        "hamres-robust, nmse, power-residual, rmse" in message
    )
    assert isinstance(info.value, InputError)  # so the CLI turns it into exit code 2

    with pytest.raises(
        RegistryError, match=re.escape("unknown oracle 'zzz'. Known: mujoco, pinocchio")
    ):
        Registry("oracles", registry.BUILTIN_ORACLES).get("zzz")
    with pytest.raises(RegistryError, match="unknown registry kind 'generator'; did you mean"):
        registry.get("generator", "dpf")


def test_import_failures_are_one_line_registry_errors(monkeypatch):
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    reg = Registry("metrics", {"missing-attr": "json:no_such_thing", "missing-mod": "no_mod_x:f"})
    with pytest.raises(RegistryError) as info:
        reg.get("missing-attr")
    assert str(info.value) == (
        "metric 'missing-attr' (built-in) failed to import 'json:no_such_thing': "
        "AttributeError: module 'json' has no attribute 'no_such_thing'"
    )
    assert isinstance(info.value.__cause__, AttributeError)  # --debug shows the real traceback
    with pytest.raises(RegistryError, match="ModuleNotFoundError: No module named 'no_mod_x'"):
        reg.get("missing-mod")


def test_runtime_register(monkeypatch):
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", "1")
    reg = Registry("generators", {"dpf": "hamcheck.generators.dpf:DPF"})

    class MyGen:
        pass

    reg.register("mine", MyGen, origin="my-notebook")
    reg.register("mine", MyGen, origin="my-notebook")  # the same object again: harmless
    reg.register("dumps", "json:dumps")
    assert reg.get("mine") is MyGen and reg.get("dumps") is json.dumps
    rows = {e.name: (e.origin, e.target) for e in reg.entries()}
    assert rows["mine"] == ("my-notebook", f"{__name__}:test_runtime_register.<locals>.MyGen")
    assert rows["dumps"] == ("runtime", "json:dumps")

    with pytest.raises(RegistryError, match=r"'dpf' is already registered by builtin"):
        reg.register("dpf", MyGen)
    with pytest.raises(RegistryError, match=re.escape("must look like 'package.module:Object'")):
        reg.register("bad", "not a target")
    with pytest.raises(RegistryError, match="must look like"):
        reg.register("bad", "json:")
    with pytest.raises(RegistryError, match="non-empty string"):
        reg.register("", MyGen)


@pytest.mark.parametrize(
    ("value", "disabled"),
    [("1", True), ("true", True), ("YES", True), ("", False), ("0", False), ("false", False)],
)
def test_disable_switch_values(monkeypatch, value, disabled):
    monkeypatch.setenv("HAMCHECK_DISABLE_PLUGINS", value)
    assert registry.plugins_disabled() is disabled
