"""The sampling layer (hamcheck.sampling): the Guidance protocol and its declared options, the
per-call StepContext, the DDIM step against its closed form, and the layering."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import SRC, run_python
from diffusion_helpers import quadratic_h
from hamcheck.errors import InputError
from hamcheck.guidance.gradient import GradientGuidance
from hamcheck.guidance.none import NoGuidance
from hamcheck.guidance.snis import SNISGuidance
from hamcheck.nn.diffusion_core import CosineSchedule
from hamcheck.sampling.ddim import DDIMSampler
from hamcheck.sampling.guidance import (
    UNSET,
    Guidance,
    GuidanceOption,
    accepts_option,
    declared_options,
    declares_options,
    resolve_guidance,
)
from hamcheck.sampling.observed import Observed
from hamcheck.sampling.problem import GuidanceProblem
from hamcheck.sampling.steps import DDIMStep, StepContext

torch.set_num_threads(1)

PER_CALL = ("observed", "noise_generator", "select_generator", "denoise", "problem")

# -- the protocol and its declared options ------------------------------------------------


@pytest.mark.parametrize(
    "make", [NoGuidance, lambda: GradientGuidance(quadratic_h), lambda: SNISGuidance(quadratic_h)]
)
def test_builtin_strategies_are_guidance(make):
    strategy = make()
    assert isinstance(strategy, Guidance)
    assert declares_options(type(strategy)) and declares_options(strategy)


def _table(cls):
    return {
        o.name: (o.flag, o.default, o.eval_value, o.pipeline)
        for o in declared_options(cls).values()
    }


def test_declared_options_of_the_builtins():
    assert declared_options(NoGuidance) == {}
    assert _table(GradientGuidance) == {
        "energy": (None, None, None, True),
        "eta": ("--eta", 0.01, 0.01, False),
        "normalize": (None, False, False, False),
        "inner_steps": (None, 1, 1, False),
        "window": (None, None, None, False),
        "lag": ("--lag", 1, 1, False),
        "form": ("--energy-form", "state", "state", False),
    }
    assert _table(SNISGuidance) == {
        "energy": (None, None, None, True),
        "m": ("--candidates", 4, 4, False),
        "lam": ("--lam", 1.0, 1e4, False),
        "lag": ("--lag", 1, 100, False),
        "form": ("--energy-form", "state", "state", False),
        "noise_eta": (None, 1.0, 1.0, False),
    }
    assert declared_options(SNISGuidance)["form"].choices == ("state", "momentum")
    assert all(o.help for o in declared_options(SNISGuidance).values())


@pytest.mark.parametrize("cls", [NoGuidance, GradientGuidance, SNISGuidance])
def test_declarations_match_the_constructor(cls):
    """Every declared option is a keyword of __init__ with the declared class default."""
    params = inspect.signature(cls).parameters
    for option in declared_options(cls).values():
        assert option.name in params, option.name
        assert params[option.name].default == option.default, option.name
    if cls is not NoGuidance:  # NoGuidance's **options only exists to refuse them
        assert set(declared_options(cls)) == set(params)


class _Plugin:
    """A third-party strategy from before declarations: options come from __init__."""

    name = "plugin"
    options = "not declarations"  # an unrelated attribute of the same name

    def __init__(self, energy=None, lam: float = 2.0, *, window, steps=None, **rest):
        self.lam = lam

    def step(self, step, context):
        raise NotImplementedError


def test_declared_options_of_a_plugin_come_from_its_init():
    assert not declares_options(_Plugin)
    options = declared_options(_Plugin)
    assert list(options) == ["energy", "lam", "window", "steps"]
    assert options["energy"].pipeline and options["energy"].flag is None
    assert options["lam"] == GuidanceOption("lam", None, float, 2.0)
    assert options["window"].required and options["window"].eval_value is UNSET
    assert options["steps"].type is object and not options["steps"].pipeline
    assert accepts_option(_Plugin, "lam") and accepts_option(_Plugin, "anything")  # **rest
    assert not accepts_option(SNISGuidance, "eta") and accepts_option(SNISGuidance, "m")
    assert not accepts_option(NoGuidance, "m")


def test_resolve_guidance():
    assert isinstance(resolve_guidance(None), NoGuidance)
    assert isinstance(resolve_guidance("snis"), SNISGuidance)
    strategy = SNISGuidance(quadratic_h)
    assert resolve_guidance(strategy) is strategy
    with pytest.raises(InputError, match="not a guidance strategy"):
        resolve_guidance(object())


def test_the_protocol_and_the_strategies_import_no_torch():
    """None takes no torch at all; the energy-based strategies' classes and declarations
    (which hamcheck eval --help reads) import without it, nor numpy."""
    code = (
        "import sys\n"
        "from hamcheck.sampling import Guidance, GuidanceOption, declared_options\n"
        "from hamcheck.sampling.guidance import resolve_guidance\n"
        "from hamcheck.guidance.none import NoGuidance\n"
        "from hamcheck.guidance.gradient import GradientGuidance\n"
        "from hamcheck.guidance.snis import SNISGuidance\n"
        "assert isinstance(resolve_guidance(None), NoGuidance)\n"
        "assert isinstance(NoGuidance(), Guidance)\n"
        "assert declared_options(SNISGuidance)['m'].flag == '--candidates'\n"
        "assert SNISGuidance('pinocchio', m=2).m == 2 and GradientGuidance(eta=0.5).eta == 0.5\n"
        "print('HEAVY', sorted({'torch', 'numpy'} & set(sys.modules)))\n"
    )
    proc = run_python(code)
    assert proc.returncode == 0, proc.stderr
    assert "HEAVY []" in proc.stdout


# -- the loop: one StepContext per call, nothing on the sampler ---------------------------


class _OracleDenoiser:
    """The exact ε-predictor of a dataset holding one point: ε = (x - √ᾱ s*)/√(1-ᾱ)."""

    def __init__(self, sampler, target):
        self.sampler, self.target = sampler, target

    def __call__(self, x, k, step):
        alpha_bar = self.sampler.alpha_bar(k)
        reps = x.shape[0] // self.target.shape[0]
        return (x - alpha_bar**0.5 * self.target.repeat_interleave(reps, 0)) / (
            1 - alpha_bar
        ) ** 0.5


def _run(guidance, eta=0.5, seed=0):
    """Sample B=3 trajectories of 7 rows with observed rows 0..1, noise drawn (η > 0)."""
    sampler = DDIMSampler(CosineSchedule(1000), steps=6, eta=eta, clip=5.0)
    gen = torch.Generator().manual_seed(seed)
    target = torch.randn(3, 7, 4, generator=gen)
    observed = Observed(torch.arange(2), torch.randn(3, 2, 4, generator=gen),
                        torch.randn(3, 2, 4, generator=gen))  # fmt: skip
    problem = GuidanceProblem(lambda z: z, torch.zeros(3, 7, 2), 0.01, 2)
    x_init = torch.randn(3, 7, 4, generator=gen)
    out = sampler.sample(
        _OracleDenoiser(sampler, target), x_init, guidance, torch.Generator().manual_seed(seed + 1),
        observed, problem, select_generator=torch.Generator().manual_seed(seed + 2),
    )  # fmt: skip
    return sampler, out


class _Watcher:
    """Records the sampler's attributes and the context at every step."""

    name = "watcher"
    options = ()

    def __init__(self):
        self.seen = []

    def step(self, step, context):
        assert isinstance(step, DDIMStep) and isinstance(context, StepContext)
        self.seen.append((dict(vars(context.sampler)), context))
        return NoGuidance().step(step, context)


def test_the_sampler_holds_no_per_call_state():
    watcher = _Watcher()
    assert isinstance(watcher, Guidance)
    sampler, _ = _run(watcher)
    before = dict(vars(DDIMSampler(CosineSchedule(1000), steps=6, eta=0.5, clip=5.0)))
    after = dict(vars(sampler))
    assert set(after) == set(before) and not set(after) & set(PER_CALL)
    assert len(watcher.seen) == 6
    contexts = {id(context) for _, context in watcher.seen}
    assert len(contexts) == 1  # one context per sample call
    for state, context in watcher.seen:
        assert set(state) == set(before)  # nothing attached during the call either
        assert context.sampler is sampler and isinstance(context.problem, GuidanceProblem)
        assert context.observed is not None and context.denoise is not None
        assert context.noise_generator is not None and context.select_generator is not None
    again = _Watcher()
    _run(again)
    assert again.seen[0][1] is not watcher.seen[0][1]  # a fresh context for every call


def test_the_context_applies_its_own_observed_pairs():
    sampler = DDIMSampler(CosineSchedule(1000), steps=4, clip=None)
    values, noise = torch.ones(2, 1, 3), torch.zeros(2, 1, 3)
    context = StepContext(sampler, lambda x, k, i: x, Observed(torch.arange(1), values, noise))
    x0 = torch.zeros(2, 5, 3)
    assert torch.equal(context.update(x0, x0, 1.0, 0.0, None)[:, :1], values)
    assert torch.equal(sampler.update(x0, x0, 1.0, 0.0, None), x0)  # the sampler has none
    clean, _ = context.clean(torch.zeros(2, 5, 3), torch.zeros(2, 5, 3), 10)
    assert torch.equal(clean[:, :1], values)
    gen_a, gen_b = torch.Generator().manual_seed(1), torch.Generator().manual_seed(1)
    drawn = StepContext(sampler, None, noise_generator=gen_a).draw_noise((2, 3), x0)
    assert torch.equal(drawn, torch.randn((2, 3), generator=gen_b))
    assert context.alpha_bar(-1) == 1.0 and context.sampler.timesteps == sampler.timesteps
    with pytest.raises(AttributeError):
        _ = context.timesteps  # the sampler's settings are on context.sampler only


# -- the DDIM step against its closed form ------------------------------------------------


def _cosine_alpha_bar(diffusion_steps: int, s: float = 0.008, max_beta: float = 0.999):
    """ᾱ_k of Nichol & Dhariwal's cosine schedule in numpy: f(u) = cos²((u/K + s)/(1 + s)·π/2),
    β_k = min(1 − f(k+1)/f(k), 0.999), ᾱ_k = Π_{j<=k} (1 − β_j)."""
    u = np.arange(diffusion_steps + 1) / diffusion_steps
    f = np.cos((u + s) / (1 + s) * np.pi / 2) ** 2
    return np.cumprod(1 - np.minimum(1 - f[1:] / f[:-1], max_beta))


def _ddim_closed_form(x, eps, alpha_bar, alpha_bar_prev, eta, z):
    """Song et al.'s DDIM step from x at ᾱ to ᾱ_prev with ε̂ = eps and noise z (numpy):
    x̂0 = (x − √(1−ᾱ) ε̂)/√ᾱ, σ = η √((1−ᾱ_prev)/(1−ᾱ)) √(1 − ᾱ/ᾱ_prev),
    x_prev = √ᾱ_prev x̂0 + √(1−ᾱ_prev−σ²) ε̂ + σ z."""
    x0 = (x - np.sqrt(1 - alpha_bar) * eps) / np.sqrt(alpha_bar)
    sigma = (
        eta
        * np.sqrt((1 - alpha_bar_prev) / (1 - alpha_bar))
        * np.sqrt(1 - alpha_bar / alpha_bar_prev)
    )
    return np.sqrt(alpha_bar_prev) * x0 + np.sqrt(1 - alpha_bar_prev - sigma**2) * eps + sigma * z


class _Recorder:
    """Plain DDIM (NoGuidance) that keeps every DDIMStep it is shown."""

    name = "recorder"
    options = ()

    def __init__(self):
        self.steps = []

    def step(self, step, context):
        self.steps.append(step)
        return NoGuidance().step(step, context)


@pytest.mark.parametrize("eta", [0.0, 0.6, 1.0])
def test_every_ddim_step_is_the_closed_form_with_a_linear_denoiser(eta):
    """ε̂ = W x + b, not the oracle of any data set, so x̂0 and the update depend on ᾱ_k,
    ᾱ_{k_prev} and σ(η) separately; each step of the sampler must equal the closed form with
    ᾱ from the cosine formula at the grid's own k and k_prev (ᾱ = 1 after k = 0), and the
    noise z of the same generator stream drawn where σ > 0."""
    K, grid = 1000, [999, 749, 500, 250, 0]
    abar = _cosine_alpha_bar(K)
    gen = torch.Generator().manual_seed(4)
    W = 0.8 * torch.eye(3, dtype=torch.float64) + 0.1 * torch.randn(
        3, 3, generator=gen, dtype=torch.float64
    )
    b = 0.2 * torch.randn(3, generator=gen, dtype=torch.float64)
    x_init = torch.randn(2, 5, 3, generator=gen, dtype=torch.float64)
    recorder = _Recorder()
    sampler = DDIMSampler(CosineSchedule(K), steps=len(grid), eta=eta, clip=None)
    assert sampler.timesteps == grid
    out = sampler.sample(
        lambda x, k, i: x @ W.T + b, x_init, recorder, torch.Generator().manual_seed(9)
    )
    assert [s.k for s in recorder.steps] == grid
    noise = torch.Generator().manual_seed(9)  # the sampler's stream, drawn as it draws it
    latents = [s.x.numpy() for s in recorder.steps] + [out.numpy()]
    Wn, bn = W.numpy(), b.numpy()
    for i, k in enumerate(grid):
        ab, abp = abar[k], (abar[grid[i + 1]] if i + 1 < len(grid) else 1.0)
        x = latents[i]
        step_eta = eta if i + 1 < len(grid) else 0.0  # the last step lands on x̂0
        sigma = step_eta * np.sqrt((1 - abp) / (1 - ab)) * np.sqrt(1 - ab / abp)
        step = recorder.steps[i]
        assert step.alpha_bar == pytest.approx(ab, rel=1e-12), f"ᾱ_k at k={k}"
        assert step.alpha_bar_prev == pytest.approx(abp, rel=1e-12), f"ᾱ_prev after k={k}"
        assert step.sigma == pytest.approx(sigma, rel=1e-12, abs=1e-15), f"σ at k={k}"
        z = torch.randn(x.shape, generator=noise, dtype=torch.float64).numpy() if sigma > 0 else 0
        eps = x @ Wn.T + bn
        want = _ddim_closed_form(x, eps, ab, abp, step_eta, z)
        np.testing.assert_allclose(latents[i + 1], want, rtol=1e-9, atol=1e-12,
                                   err_msg=f"DDIM step {i} (k={k}, eta={eta})")  # fmt: skip
        if i == 2:  # ᾱ_k, ᾱ_prev and η each move this step far past the tolerance above
            zz = np.random.default_rng(0).normal(size=x.shape)
            base = _ddim_closed_form(x, eps, ab, abp, 0.5, zz)
            for a, ap, e in ((abar[k - 1], abp, 0.5), (ab, abar[grid[i + 1] - 1], 0.5),
                             (ab, abp, 0.0)):  # fmt: skip
                moved = _ddim_closed_form(x, eps, a, ap, e, zz)
                assert np.abs(moved - base).max() > 1e-6 * np.abs(base).max()


# -- layering -----------------------------------------------------------------------------


def _hamcheck_imports(package: str) -> dict[str, set[str]]:
    """{file: the hamcheck modules it imports}, function-level imports included."""
    found = {}
    for path in sorted((SRC / "hamcheck" / package).glob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
                if node.module == "hamcheck":  # from hamcheck import registry
                    names.update(f"hamcheck.{alias.name}" for alias in node.names)
            elif isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
        found[str(path.relative_to(SRC))] = {n for n in names if n.startswith("hamcheck")}
    return found


def _top(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_layers_import_downward_only():
    allowed = {"errors", "types", "files", "registry", "nn", "metrics", "oracles", "arms",
               "data", "sampling", ""}  # fmt: skip
    for path, modules in _hamcheck_imports("sampling").items():
        assert {_top(m) for m in modules} <= allowed, (path, modules)
    for package, other in (("generators", "guidance"), ("guidance", "generators")):
        for path, modules in _hamcheck_imports(package).items():
            tops = {_top(m) for m in modules}
            assert not tops & {other, "train", "evaluate", "report", "cli", "scoring"}, path


def test_sampling_package_exports_lazily():
    import hamcheck.sampling as sampling

    assert sampling.DDIMSampler is DDIMSampler and sampling.StepContext is StepContext
    assert set(sampling.__all__) <= set(dir(sampling))
    with pytest.raises(AttributeError):
        _ = sampling.nothing


def test_guidance_source_resolves_through_the_one_hamiltonian_resolver():
    source = Path(SRC / "hamcheck" / "guidance" / "sources.py").read_text()
    assert "resolve_hamiltonian" in source and "hamcheck.train" not in source
