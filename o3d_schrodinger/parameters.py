"""The one definition of :func:`~o3d_schrodinger.describe`'s options.

Each :class:`Parameter` holds its default, unit, check and documentation, and says whether it
changes the signature and when it is read. From this table come :func:`describe`'s defaults
(a test holds its signature to :data:`DEFAULTS`), the command line's flags and ``--help``
(:func:`add_arguments`), the checks made before any work (:func:`resolve`: every option is
checked, used or not), ``params["options"]`` of a description, and the rule by which two
signatures may be compared (:func:`signature_options`, :func:`mismatches`).

Defaults are dimensionless numbers times units the surface provides (see
:mod:`~o3d_schrodinger.pipeline`): ``lambda_u = kappa / area`` (eigenvalues), ``1 / lambda_u``
(time) and the texture length ``ell = max(texture_scale sqrt(area), median edge)``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from o3d_schrodinger.discretization.base import BuildOptions
from o3d_schrodinger.discretization.belkin import BANDWIDTH_RULES
from o3d_schrodinger.discretization.opencl import BACKENDS
from o3d_schrodinger.discretization.operators import OPERATORS
from o3d_schrodinger.discretization.potentials import POTENTIALS, potential_entry
from o3d_schrodinger.errors import ParameterMismatchError
from o3d_schrodinger.spectral.smoothing import TEXTURE_SCALE
from o3d_schrodinger.io.checks import check_bandwidth, check_histogram_upper
from o3d_schrodinger.io.mesh import MIN_COMPONENT
from o3d_schrodinger.signature.histogram import HISTOGRAM_RULES
from o3d_schrodinger.signature.kinds import DEFAULT_SIGNATURE, KINDS, SIGNATURES
from o3d_schrodinger.spectral.spectrum import solver_threads

__all__ = ["Parameter", "PARAMETERS", "DEFAULTS", "T0", "ALPHA0", "BETA0", "SMOOTHING0",
           "TEXTURE_SCALE", "resolve", "signature_options", "key_options", "differences", "mismatches",
           "options_of", "check_comparable", "add_arguments", "from_arguments", "parameter",
           "used", "Options", "resolve_options"]

#: Dimensionless time (in ``1 / lambda_u``): the 100-term expansion has converged (the last
#: mode's weight is about e^-25) while the first modes keep weights above 0.6.
T0 = 0.01
#: Potential strength (in ``lambda_u``): over the time ``t`` a walk where ``log(1 + beta |grad
#: I|) = 1`` is attenuated by e^-1.
ALPHA0 = 1.0 / T0
#: Gradient scale, in texture lengths.
BETA0 = 1.0
#: Smoothing of the intensity before its gradient, in squared texture lengths (2: over 2 ell).
SMOOTHING0 = 2.0

#: Largest ``alpha0`` and ``beta0``: 10^4 times their defaults. There the potential outweighs
#: the first 100 eigenvalues of the Laplacian (about 1250 units) a thousandfold and the
#: geometry's share of the spectrum is gone; by 1e12 the eigen-solve's rounding outweighs it
#: (a scaled copy of a sphere at spectrum distance 7e-4, at 1e15 0.7), 1e300 overflows.
STRENGTH_MAX = 1e6
#: Largest ``texture_scale`` (in sqrt(area)): a texture length ten times the size of the shape,
#: over which the smoothing has erased every texture (from 1e8 on V is 0; at 1e300 the
#: smoothing's factorisation is singular).
TEXTURE_SCALE_MAX = 10.0


def _always(options) -> bool:
    return True


def _method_reads(options) -> frozenset:
    """The options the signature kind and the potential of ``options`` read (their tables:
    :attr:`Kind.reads <o3d_schrodinger.signature.base.Kind.reads>`,
    :attr:`Potential.options <o3d_schrodinger.discretization.potentials.Potential.options>`);
    empty for a name that is neither (it is refused by the checks)."""
    full = {**DEFAULTS, **options}
    kind = KINDS.get(full["signature"]) if isinstance(full["signature"], str) else None
    try:
        pot = potential_entry(full["potential"])
    except ValueError:
        pot = None
    return ((kind.reads(full) if kind is not None else frozenset())
            | (frozenset(pot.options) if pot is not None else frozenset()))


def _reader(name):
    def used(options) -> bool:
        return name in _method_reads(options)
    used.__name__ = f"read_by_kind_or_potential({name!r})"
    return used


def _belkin_used(options) -> bool:
    return options.get("operator") == "belkin"


def _signature_help() -> str:
    """The ``signature`` option's help: the default kind first, then the others (the kinds'
    descriptions)."""
    names = [DEFAULT_SIGNATURE] + [n for n in KINDS if n != DEFAULT_SIGNATURE]
    words = [KINDS[n].description for n in names]
    return ", ".join(words[:-1]) + ", or " + words[-1]


# --------------------------------------------------------------------------- checks
def _choice(choices):
    def check(name, value):
        if not isinstance(value, str) or value not in choices:
            raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")
        return value
    return check


def _positive_int(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _number(name, value, *, positive=False):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v) or (v <= 0 if positive else v < 0):
        raise ValueError(f"{name} must be a finite number {'> 0' if positive else '>= 0'}, "
                         f"got {value!r}")
    return v


def _positive(name, value):
    return _number(name, value, positive=True)


def _non_negative(name, value):
    return _number(name, value)


def _at_most(limit, why):
    def check(name, value):
        v = _number(name, value)
        if v > limit:
            raise ValueError(f"{name} must be at most {limit:g} ({why}), got {value!r}")
        return v
    return check


def _fraction(name, value):
    v = _number(name, value)
    if v > 1:
        raise ValueError(f"{name} must lie in [0, 1], got {value!r}")
    return v


def _bool(name, value):
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}")
    return value


def _bandwidth(name, value):
    if isinstance(value, str):
        if value not in BANDWIDTH_RULES:
            raise ValueError(f"{name} must be " + ", ".join(repr(r) for r in BANDWIDTH_RULES)
                             + f" or a number, got {value!r}")
        return value
    return check_bandwidth(value)


def _threads(name, value):
    if value is None or value == "auto":
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} must be 'auto', a positive integer or None, got {value!r}")
    return int(value)


def _upper(name, value):
    return check_histogram_upper(value)


@dataclass(frozen=True)
class Parameter:
    """One option of :func:`~o3d_schrodinger.describe`.

    Attributes
    ----------
    name : str
        The keyword (the flag is ``--`` plus it with ``-`` for ``_``).
    default : object
    doc : str
        One sentence for ``--help`` and the docs.
    check : callable
        ``check(name, value) -> value``: the value to use, or ``TypeError`` / ``ValueError``
        naming the option, what was expected and what arrived.
    unit : str or None
        What the number is counted in.
    choices : tuple or None
        The allowed values of a choice.
    signature : bool
        It changes the signature: two signatures are comparable only when these agree (where
        they are used).
    used : callable
        ``used(options) -> bool``: whether the value is read for these options (a value that is
        not read is still checked, and is not compared).
    cli : bool
        Offered as a command-line flag.
    """

    name: str
    default: Any  # its type is the option's: str, int, float, bool or None
    doc: str
    check: Callable[[str, Any], Any]
    unit: str | None = None
    choices: tuple | None = None
    signature: bool = True
    used: Callable[[Mapping[str, Any]], bool] = field(default=_always)
    cli: bool = True

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


PARAMETERS: tuple[Parameter, ...] = (
    Parameter("potential", "log-gradient", "the potential V: 'none' is plain heat diffusion; "
              "'log-gradient' the paper's alpha log(1 + beta |grad I|)", _choice(POTENTIALS),
              choices=POTENTIALS),
    Parameter("k", 100, "eigenpairs (the mesh needs k + 2 vertices)", _positive_int),
    Parameter("samples", 100, "farthest-point sources of the distance histogram, and the "
              "cells of the local signature",
              _positive_int, used=_reader("samples")),
    Parameter("bins", 120, "bins of the distance histogram", _positive_int,
              used=_reader("bins")),
    Parameter("backend", "auto", "implementation of the operator and gradient: 'auto' is the "
              "first OpenCL device that builds the kernels, else NumPy", _choice(BACKENDS),
              choices=BACKENDS, signature=False),
    Parameter("operator", "cotangent", "surface Laplacian: 'cotangent' (stiffness and lumped "
              "mass) or 'belkin' (the paper's Gaussian one-ring)", _choice(OPERATORS),
              choices=OPERATORS),
    Parameter("signature", DEFAULT_SIGNATURE, _signature_help(), _choice(SIGNATURES),
              choices=SIGNATURES),
    Parameter("bandwidth", "robust", "Gaussian bandwidth of operator 'belkin': 'robust', "
              "'paper' (median edge / 5) or a number (a squared length)", _bandwidth,
              unit="length^2", used=_belkin_used),
    Parameter("t0", T0, "diffusion time of the distances", _positive, unit="1/lambda_u = "
              "area/kappa", used=_reader("t0")),
    Parameter("alpha0", ALPHA0, "strength of the potential",
              _at_most(STRENGTH_MAX, "beyond it the texture term drowns the geometry and "
                       "the eigen-solve's rounding grows with it"),
              unit="lambda_u = kappa/area", used=_reader("alpha0")),
    Parameter("beta0", BETA0, "scale of the texture gradient",
              _at_most(STRENGTH_MAX, "beyond it the texture term drowns the geometry and "
                       "the eigen-solve's rounding grows with it"),
              unit="texture lengths", used=_reader("beta0")),
    Parameter("histogram", "rms", "binning rule: 'rms' (distances over the RMS pair distance, "
              "fixed range) or 'max' (over the largest)", _choice(HISTOGRAM_RULES),
              choices=HISTOGRAM_RULES, used=_reader("histogram")),
    Parameter("histogram_upper", 3.0, "upper end of the binned range", _upper,
              unit="RMS diffusion distances", used=_reader("histogram_upper")),
    Parameter("keep_largest", False, "keep only the largest connected component", _bool),
    Parameter("min_component", MIN_COMPONENT, "drop connected components under this fraction "
              "of the area as floating fragments (0 keeps all)", _fraction,
              unit="fraction of the area"),
    Parameter("threads", "auto", "threads of the eigen-solve ('auto': O3DS_THREADS, else the "
              "usable CPUs, at most 4)", _threads, signature=False),
    Parameter("keep_eigenvectors", True, "keep Description.eigenvectors", _bool,
              signature=False, cli=False),
    Parameter("smoothing", SMOOTHING0, "heat-diffusion time that denoises the colours before "
              "their gradient (0 turns it off)", _non_negative, unit="squared texture lengths",
              used=_reader("smoothing")),
    Parameter("texture_scale", TEXTURE_SCALE, "texture length ell = max(texture_scale "
              "sqrt(area), median edge) (0: the median edge)",
              _at_most(TEXTURE_SCALE_MAX, "ten times the shape's size: by then the texture "
                       "is smoothed away"),
              unit="sqrt(area)", used=_reader("texture_scale")),
)

_BY_NAME = {p.name: p for p in PARAMETERS}
#: ``{name: default}`` of every option (what :func:`~o3d_schrodinger.describe` uses), read-only:
#: the one list of the defaults (``dict(DEFAULTS)`` for a copy to change).
DEFAULTS = MappingProxyType({p.name: p.default for p in PARAMETERS})



def parameter(name: str) -> Parameter:
    """The :class:`Parameter` called ``name``.

    Parameters
    ----------
    name : str

    Returns
    -------
    Parameter

    Raises
    ------
    KeyError
        No such option (the message names the known ones).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no option {name!r}; the options are {sorted(_BY_NAME)}") from None


def resolve(options: dict | None = None, **kwargs) -> dict:
    """Every option checked (used or not) and the defaults filled in.

    Parameters
    ----------
    options : dict, optional
        Option values by name; ``kwargs`` add to them. ``None`` for ``t0``, ``alpha0``,
        ``beta0``, ``smoothing``, ``texture_scale`` or ``min_component`` means the default.

    Returns
    -------
    dict
        One value per :data:`PARAMETERS` entry, in its order.

    Raises
    ------
    TypeError
        An unknown name, or a value of the wrong type.
    ValueError
        A value out of range; the message names the option.
    """
    given = {**(options or {}), **kwargs}
    unknown = sorted(set(given) - set(_BY_NAME))
    if unknown:
        raise TypeError(f"unknown option(s) {unknown}; the options are {list(_BY_NAME)}")
    out = {}
    for p in PARAMETERS:
        value = given.get(p.name, p.default)
        if value is None and p.default is not None and p.name != "threads":
            value = p.default
        out[p.name] = p.check(p.name, value)
    fewest = KINDS[out["signature"]].min_k
    if out["k"] < fewest:  # checked here, not after every shape was described
        raise ValueError(f"k must be at least {fewest} for signature {out['signature']!r} (its "
                         f"spectrum part leaves out the constant mode), got {out['k']}")
    return out


def used(name: str, options: dict) -> bool:
    """Whether option ``name`` is read when describing with ``options``.

    Parameters
    ----------
    name : str
    options : dict
        Option values (missing ones are the defaults).

    Returns
    -------
    bool

    Examples
    --------
    >>> used("bins", {"signature": "spectrum"}), used("bins", {"signature": "both"})
    (False, True)
    """
    return bool(parameter(name).used(options))


def signature_options(options: dict) -> dict:
    """The options that decide the signature and are read for these ``options`` (others are
    left out: ``bins`` of a spectrum, ``alpha0`` of ``potential="none"``, ...): what two
    comparable signatures share, and what the cache key of a signature is made of.

    Parameters
    ----------
    options : dict
        Resolved options (:func:`resolve`, or ``Description.params["options"]``).

    Returns
    -------
    dict
    """
    full = resolve({k: v for k, v in options.items() if k in _BY_NAME})
    return {p.name: full[p.name] for p in PARAMETERS if p.signature and p.used(full)}


def key_options(options: dict) -> dict:
    """Every option that can shape a signature (:attr:`Parameter.signature`), resolved, whether
    these ``options`` read it or not: what the cache key of a signature and the identity of an
    index are made of (so an index keeps the parameters it was built with, all of them).

    Parameters
    ----------
    options : dict
        Options (resolved or not).

    Returns
    -------
    dict
    """
    full = resolve({k: v for k, v in options.items() if k in _BY_NAME})
    return {p.name: full[p.name] for p in PARAMETERS if p.signature}


def differences(a: dict, b: dict, *, unread: bool = False) -> list[tuple]:
    """``[(name, value in a, value in b), ...]``: the options in which two option sets make
    signatures that cannot be compared (:func:`signature_options`; ``"(not used)"`` where one
    set does not read the option), in the table's order; with ``unread``, every option that can
    shape a signature (:func:`key_options`: what differs between two cache keys or indexes).
    The one rule of "what differs": :func:`mismatches`, the cache key and the index's refusal
    all follow it.

    Parameters
    ----------
    a, b : dict
        Options (resolved or not).
    unread : bool
        Also the options neither set reads.

    Returns
    -------
    list of (str, object, object)
    """
    which = key_options if unread else signature_options
    sa, sb = which(a), which(b)
    out = []
    for name in sorted(set(sa) | set(sb), key=list(_BY_NAME).index):
        va, vb = sa.get(name, "(not used)"), sb.get(name, "(not used)")
        if va != vb:
            out.append((name, va, vb))
    return out


def mismatches(a: dict, b: dict) -> list[str]:
    """``["potential: 'none' against 'log-gradient'", ...]``: where two option sets make
    signatures that cannot be compared (empty when they can; :func:`differences`).

    Parameters
    ----------
    a, b : dict
        Options (resolved or not).

    Returns
    -------
    list of str
    """
    return [f"{name}: {va!r} against {vb!r}" for name, va, vb in differences(a, b)]


def options_of(params: dict) -> dict:
    """The describe options a description was made with, resolved: ``params["options"]``, or
    for a dict of describe keywords (an index's parameters) its option values, the defaults
    filled in.

    Parameters
    ----------
    params : dict
        ``Description.params``, or describe keywords.

    Returns
    -------
    dict
        Every option (:func:`resolve`).
    """
    opts = params.get("options")
    if not isinstance(opts, dict):
        opts = {}
        for name, value in params.items():
            try:
                opts[name] = parameter(name).check(name, value)
            except (KeyError, TypeError, ValueError):
                continue  # not an option, or a record's derived value of the same name
    return resolve({k: v for k, v in opts.items() if k in _BY_NAME})


def check_comparable(params_a: dict, params_b: dict, *, what=("first", "second")) -> None:
    """Raise :class:`~o3d_schrodinger.errors.ParameterMismatchError` listing every option in
    which two descriptions' ``params`` differ where it shapes the signature (:func:`mismatches`).

    Parameters
    ----------
    params_a, params_b : dict
        ``Description.params`` (or describe option dicts).
    what : (str, str)
        How the message names the two.
    """
    diff = mismatches(options_of(params_a), options_of(params_b))
    if diff:
        raise ParameterMismatchError(
            f"the {what[0]} and {what[1]} signatures were made with other parameters ("
            + "; ".join(diff) + "): their distance would mean nothing; describe both with the "
            "same options, or pass allow_mismatch=True")


# --------------------------------------------------------------------------- the command line
def _cli_type(p: Parameter):
    if p.name == "bandwidth":
        def bandwidth(text):
            try:
                return float(text)
            except ValueError:
                return text
        return bandwidth
    if p.name == "threads":
        def threads(text):
            return text if text == "auto" else int(text)
        return threads
    if isinstance(p.default, bool):
        return None
    if isinstance(p.default, int):
        return int
    if isinstance(p.default, float):
        return float
    return str


def add_arguments(parser, *, defaults: dict | None = None, skip=()) -> None:
    """Add every command-line option of :data:`PARAMETERS` to an ``argparse`` parser.

    The flags are the names with ``-`` for ``_`` (``--min-component``); ``--help`` shows each
    one's default and unit. Values are checked by :func:`resolve` (:func:`from_arguments`),
    not by ``argparse``, so that the messages are the library's.

    Parameters
    ----------
    parser : argparse.ArgumentParser
    defaults : dict, optional
        Other defaults for some options (e.g. ``{"potential": "none"}``).
    skip : iterable of str
        Options not to add.
    """
    defaults = {**DEFAULTS, **(defaults or {})}
    for p in PARAMETERS:
        if not p.cli or p.name in skip:
            continue
        unit = f", in {p.unit}" if p.unit else ""
        help_text = f"{p.doc} (default: {defaults[p.name]}{unit})".replace("%", "%%")
        if isinstance(p.default, bool):
            parser.add_argument(p.flag, action="store_true", default=defaults[p.name],
                                help=help_text)
        else:  # a one-letter option also takes one dash (-k as --k, as query's -k)
            flags = [p.flag] + ([f"-{p.name}"] if len(p.name) == 1 else [])
            parser.add_argument(*flags, type=_cli_type(p), choices=p.choices,
                                default=defaults[p.name], help=help_text,
                                metavar=None if p.choices else p.name.upper())


def from_arguments(args) -> dict:
    """The options of parsed :func:`add_arguments` (those the parser has), unchecked.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    dict
    """
    return {p.name: getattr(args, p.name) for p in PARAMETERS if hasattr(args, p.name)}


# --------------------------------------------------------------------------- one call's options
@dataclass(frozen=True)
class Options:
    """The checked options of one :func:`describe` call (each documented there), made by
    :func:`resolve_options`; ``t0``, ``alpha0`` and ``beta0`` are resolved to numbers."""

    potential: str
    k: int
    samples: int
    bins: int
    backend: str
    operator: str
    signature: str
    bandwidth: object
    t0: float
    alpha0: float
    beta0: float
    histogram: str
    histogram_upper: float
    keep_largest: bool
    min_component: float
    threads: int | None
    keep_eigenvectors: bool
    smoothing: float
    texture_scale: float
    #: Every option as resolved (``threads`` as given), the JSON-able ``params["options"]``.
    values: dict = field(default_factory=dict, compare=False)

    def build_options(self) -> BuildOptions:
        """What a discretisation builder reads of these options."""
        return BuildOptions(operator=self.operator, bandwidth=self.bandwidth, backend=self.backend,
                            need_colors=potential_entry(self.potential).needs_colors,
                            min_vertices=self.k + 2, keep_largest=self.keep_largest,
                            min_component=self.min_component)


def resolve_options(**options) -> Options:
    """Check :func:`describe`'s options before any work and resolve the defaults.

    Every option is checked, whether this call reads it or not
    (:func:`resolve`): each error names the option, what was
    expected and what arrived (``ValueError`` for an unknown choice or a number out of range,
    ``TypeError`` for a value of the wrong type or an unknown name).

    Parameters
    ----------
    **options
        :func:`describe`'s keyword-only options (missing ones take their defaults).

    Returns
    -------
    Options
    """
    values = resolve(options)
    return Options(**{**values, "threads": solver_threads(values["threads"])}, values=values)
