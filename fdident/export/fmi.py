"""The C sources and model descriptions of fdident's FMUs (FMI 2.0 and 3.0, ME and CS).

An FMU's sources (``sources/`` in the archive, complete: they include only each other, the
C library and the FMI headers, shipped beside them):

- ``fdident_model.c``: CasADi-generated C (:func:`model_functions`) of the damper's state
  derivative and outputs and of one Radau IIA element of Co-Simulation (its stage equations,
  their Jacobian and the embedded error estimate), all in the states ``s`` = model state minus
  rest state (zero at rest whatever the parameters);
- ``fdident_model.h``: sizes, the parameters' start values, the Co-Simulation tolerances, the
  instantiation token and which interfaces the FMU has (``FDIDENT_HAS_ME``/``_CS``);
- ``fmu_core.h``: the instance (variables by value reference, the Co-Simulation step with
  error control) over fdident's element solver ``radau_element.h`` and step-size controller
  ``step_control.h`` (copied as they are);
- ``fmi2.c`` or ``fmi3.c``: the FMI 2.0 or 3.0 functions around the core.

Only the two ``.c`` files are compiled (``buildDescription.xml`` for FMI 3.0,
``<SourceFiles>`` for FMI 2.0); headers are never listed as sources.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import uuid
import xml.etree.ElementTree as ET
from importlib.resources import files
from pathlib import Path

import casadi as ca

from fdident.errors import ExportError
from fdident.integrate.build import header_text
from fdident.integrate.elements import generated_c
from fdident.integrate.radau import RADAU2
from fdident.model.damper import OUTPUT_NAMES, DamperModel

#: Co-Simulation error control: an element is accepted when its embedded error is at most
#: ATOL + RTOL·|s| per state (state units MPa, cm³), and its Newton residual at most
#: NEWTON_FRACTION of that.
RTOL = 1e-6
ATOL = 1e-8
NEWTON_FRACTION = 1e-2

#: The C files compiled into the binary, per FMI version.
C_SOURCES = {"2.0": ("fdident_model.c", "fmi2.c"), "3.0": ("fdident_model.c", "fmi3.c")}
#: The FMI headers the wrapper includes, per FMI version (shipped with FMPy).
FMI_HEADERS = {
    "2.0": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    "3.0": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}

# Value references (fmu_core.h).
VR_TIME, VR_INPUT, VR_OUTPUT, VR_PARAMETER = 0, 1, 3, 100


def _vr_state(n_outputs: int, i: int) -> int:
    return VR_OUTPUT + n_outputs + i


FUNCTIONS = ("rhs", "out", "g", "gj", "err")


def function_suffix(options) -> str:
    """The suffix of the generated functions' names: one per model (variant and options) and
    fdident/CasADi version, so two different dampers in one process never share a name."""
    from fdident import __version__
    from fdident.model.damper import as_options

    text = f"{sorted(as_options(options).as_dict().items())}|{__version__}|{ca.__version__}"
    return "_" + hashlib.sha256(text.encode()).hexdigest()[:10]


def feedthrough(options) -> dict[str, list[str]]:
    """The inputs each FMU output depends on directly (without a state between), from the
    model's expressions: none for the paper's damper, ``velocity`` for the force and rod
    force with seal friction (``friction=coulomb``)."""
    from fdident.export.fmu import INPUTS, OUTPUTS

    m = DamperModel(options)
    y = m.outputs(m.state, m.displacement, m.velocity, m.p)
    values = {name: y[i] for i, name in enumerate(OUTPUT_NAMES)}
    values["rod_force"] = values["force"] - m.parameter("A_pr") * values["gas_pressure"]
    symbols = {"displacement": m.displacement, "velocity": m.velocity}
    return {name: [i for i, _, _ in INPUTS if ca.depends_on(values[name], symbols[i])]
            for name, _, _ in OUTPUTS}  # fmt: skip


def model_functions(options, suffix: str = "") -> list[ca.Function]:
    """``fdident_fmu_{rhs,out,g,gj,err}<suffix>`` of the damper in the states ``s``
    (fmu_core.h)."""
    from fdident.export.fmu import OUTPUTS  # the output table lives with the export

    m = DamperModel(options)
    n_x = m.n_states
    rest = ca.vertcat(*DamperModel.initial_state({"p_g0": m.parameter("p_g0")}))
    s, x, v, p = ca.SX.sym("s", n_x), m.displacement, m.velocity, m.p
    rhs = m.rhs(s + rest, x, v, p)
    y = m.outputs(s + rest, x, v, p)
    values = {name: y[i] for i, name in enumerate(OUTPUT_NAMES)}
    values["rod_force"] = values["force"] - m.parameter("A_pr") * values["gas_pressure"]
    out = ca.vertcat(*(values[name] for name, _, _ in OUTPUTS))

    stages, s_in = ca.SX.sym("X", 2 * n_x), ca.SX.sym("s_in", n_x)
    u, h, tau0 = ca.SX.sym("u", 6), ca.SX.sym("h"), ca.SX.sym("tau0")
    # Over the step (τ from its start, length H): the cubic Hermite interpolant of the
    # displacement over the last interval (length L) through (x₀, v₀) and (x₁, v₁), at the
    # same fraction r = τ/H of it; the velocity is its derivative.
    x0, x1, v0, v1, span, step = u[0], u[1], u[2], u[3], u[4], u[5]
    state, position = ca.SX.sym("state", n_x), ca.SX.sym("position")
    dq_dx = ca.Function("dq_dx", [state, position, p],
                        [ca.jacobian(m.storage(state, position, p), position)])  # fmt: skip

    def inputs_at(tau):
        r = tau / step
        position = ((2 * r**3 - 3 * r**2 + 1) * x0 + (r**3 - 2 * r**2 + r) * span * v0
                    + (-2 * r**3 + 3 * r**2) * x1 + (r**3 - r**2) * span * v1)  # fmt: skip
        velocity = ((6 * r**2 - 6 * r) * (x0 - x1) / span + (3 * r**2 - 4 * r + 1) * v0
                    + (3 * r**2 - 2 * r) * v1)  # fmt: skip
        return position, velocity

    def rate(states, tau):  # d/dt Q(s, x(t)) = flux + ∂Q/∂x·v
        position, velocity = inputs_at(tau)
        return (m.flux(states + rest, position, velocity, p)
                + dq_dx(states + rest, position, p) * velocity)  # fmt: skip

    stage = [stages[i * n_x : (i + 1) * n_x] for i in range(2)]
    tau_stage = [tau0 + c * h for c in RADAU2.c]
    q_in = m.storage(s_in + rest, inputs_at(tau0)[0], p)
    scale = ca.jacobian(q_in, s_in)  # M = ∂Q/∂s at s_in: G in state units
    rates = [rate(stage[i], tau_stage[i]) for i in range(2)]
    stored = [m.storage(stage[i] + rest, inputs_at(tau_stage[i])[0], p) - q_in for i in range(2)]
    a = RADAU2.a
    g = ca.vertcat(*[
        ca.solve(scale, stored[i] - h * (a[i][0] * rates[0] + a[i][1] * rates[1]))
        for i in range(2)
    ])  # fmt: skip
    # Embedded order-2 estimate over the nodes (0, 1/3, 1), as fdident's quarter car:
    # h·(2/3 F(s_in) − F₁ + F₂/3) with h·F = A⁻¹·ΔQ at the solved stages.
    error = ca.solve(scale, 2.0 / 3.0 * h * rate(s_in, tau0) - 3.0 * stored[0] + stored[1] / 3.0)
    args = [stages, s_in, u, p, h, tau0]
    return [
        ca.Function(f"fdident_fmu_rhs{suffix}", [s, x, v, p], [rhs]),
        ca.Function(f"fdident_fmu_out{suffix}", [s, x, v, p], [out]),
        ca.Function(f"fdident_fmu_g{suffix}", args, [g]),
        ca.Function(f"fdident_fmu_gj{suffix}", args, [g, ca.densify(ca.jacobian(g, stages))]),
        ca.Function(f"fdident_fmu_err{suffix}", args, [error]),
    ]


def fmi_include_dir(version: str) -> Path | None:
    """A folder with the FMI headers of ``version`` (``$FDIDENT_FMI3_INCLUDE`` or
    ``$FDIDENT_FMI_INCLUDE``, else FMPy's copy), or None."""
    candidates = [Path(os.environ[k]) for k in ("FDIDENT_FMI_INCLUDE", "FDIDENT_FMI3_INCLUDE")
                  if os.environ.get(k)]  # fmt: skip
    with contextlib.suppress(ImportError):
        import fmpy

        candidates.append(Path(fmpy.__file__).parent / "c-code")
    for folder in candidates:
        if all((folder / name).is_file() for name in FMI_HEADERS[version]):
            return folder
    return None


def write_sources(folder: Path, version: str, interfaces: tuple[str, ...], params, options,
                  include: Path | None) -> str:  # fmt: skip
    """Write the FMU's sources into ``folder``; returns the instantiation token."""
    from fdident.parameters import PARAMETERS

    folder.mkdir(parents=True, exist_ok=True)
    suffix = function_suffix(options)
    model_c = generated_c("fdident_model", model_functions(options, suffix))
    start = ", ".join(repr(float(params[s.key])) for s in PARAMETERS)
    token_source = "\0".join([version, ",".join(interfaces), model_c, start])
    token = "{" + str(uuid.UUID(hashlib.sha256(token_source.encode()).hexdigest()[:32])) + "}"
    n_x = DamperModel.n_states
    from fdident.export.fmu import OUTPUTS

    flags = "".join(f"#define FDIDENT_HAS_{i.upper()} 1\n" for i in interfaces)
    flags += "".join(f"#define FMU_{f.upper()} fdident_fmu_{f}{suffix}\n"
                     f"#define FMU_{f.upper()}_WORK fdident_fmu_{f}{suffix}_work\n"
                     for f in FUNCTIONS)  # fmt: skip
    header = (
        "/* The damper of this FMU: sizes, start values, tolerances (written by fdident). */\n"
        "#ifndef FDIDENT_MODEL_H\n#define FDIDENT_MODEL_H\n"
        f"#define NX {n_x}\n#define NS {2 * n_x}\n#define NP {len(PARAMETERS)}\n"
        f"#define NY {len(OUTPUTS)}\n#define RTOL {RTOL!r}\n#define ATOL {ATOL!r}\n"
        f'#define NEWTON_FRACTION {NEWTON_FRACTION!r}\n#define MODEL_TOKEN "{token}"\n{flags}'
        f"static const double PARAMETER_START[NP] = {{{start}}};\n#endif\n"
    )
    wrapper = C_SOURCES[version][1]
    texts = {
        "fdident_model.c": model_c,
        "fdident_model.h": header,
        "radau_element.h": header_text("radau_element.h"),
        "step_control.h": header_text("step_control.h"),
        "fmu_core.h": files("fdident.export").joinpath("c", "fmu_core.h").read_text(),
        wrapper: files("fdident.export").joinpath("c", wrapper).read_text(),
    }
    if include is not None:
        texts.update({name: (include / name).read_text() for name in FMI_HEADERS[version]})
    for name, text in texts.items():
        (folder / name).write_text(text)
    if version == "3.0":
        root = ET.Element("fmiBuildDescription", {"fmiVersion": "3.0"})
        configuration = ET.SubElement(root, "BuildConfiguration", {"modelIdentifier": ""})
        sources = ET.SubElement(configuration, "SourceFileSet", {"language": "C99"})
        for name in C_SOURCES[version]:
            ET.SubElement(sources, "SourceFile", {"name": name})
        tree = ET.ElementTree(root)
        ET.indent(tree, space="    ")
        tree.write(folder / "buildDescription.xml", encoding="UTF-8", xml_declaration=True)
    return token


def set_build_identifier(folder: Path, identifier: str) -> None:
    path = folder / "buildDescription.xml"
    if path.exists():
        tree = ET.parse(path)
        tree.getroot().find("BuildConfiguration").set("modelIdentifier", identifier)
        ET.indent(tree, space="    ")
        tree.write(path, encoding="UTF-8", xml_declaration=True)


def _real_attributes(unit, start=None, lower=None, upper=None):
    from fdident.export.fmu import fmi_unit

    attributes = {"unit": fmi_unit(unit)}
    if start is not None:
        attributes["start"] = repr(float(start))
    if lower is not None:
        attributes["min"], attributes["max"] = repr(float(lower)), repr(float(upper))
    return attributes


def variables(params) -> list[dict]:
    """Every variable of the FMU: name, value reference, causality, variability, initial,
    description and Real attributes; ``derivative`` names the state of a derivative."""
    from fdident.export.fmu import INPUTS, OUTPUTS, STATES
    from fdident.parameters import PARAMETERS

    rows = []
    for i, (name, unit, text) in enumerate(INPUTS):
        rows.append(dict(name=name, vr=VR_INPUT + i, causality="input",
                         variability="continuous", description=text,
                         real=_real_attributes(unit, 0.0)))  # fmt: skip
    for i, (name, unit, text) in enumerate(OUTPUTS):
        rows.append(dict(name=name, vr=VR_OUTPUT + i, causality="output",
                         variability="continuous", description=text,
                         real=_real_attributes(unit)))  # fmt: skip
    for i, s in enumerate(PARAMETERS):
        rows.append(dict(name=s.key, vr=VR_PARAMETER + i, causality="parameter",
                         variability="tunable", description=s.meaning,
                         real=_real_attributes(s.unit, params[s.key], s.lower,
                                               s.upper)))  # fmt: skip
    for i, (name, unit, text) in enumerate(STATES):
        rows.append(dict(name=name, vr=_vr_state(len(OUTPUTS), i), causality="local",
                         variability="continuous", initial="exact", description=text,
                         real=_real_attributes(unit, 0.0), state=True))  # fmt: skip
    for i, (name, unit, _) in enumerate(STATES):
        rows.append(dict(name=f"der({name})", vr=_vr_state(len(OUTPUTS), len(STATES) + i),
                         causality="local", variability="continuous",
                         description=f"time derivative of {name}",
                         real=_real_attributes(f"{unit}/s"), derivative=name))  # fmt: skip
    return rows


def model_description(version: str, interfaces, identifier: str, token: str, params,
                      header: dict, units: list[ET.Element], experiment: dict,
                      annotations: dict[str, dict],
                      direct: dict[str, list[str]] | None = None) -> ET.ElementTree:  # fmt: skip
    """The modelDescription.xml of an FMU of ``version`` with ``interfaces`` (``me``, ``cs``).

    ``header`` holds the root's attributes (modelName, description, version, generationTool),
    ``annotations`` the fdident annotation's elements and their attributes, ``direct`` the
    inputs each output depends on directly (:func:`feedthrough`; none if not given).
    """
    direct = direct or {}
    rows = variables(params)
    if "me" not in interfaces:  # the derivatives are of no use to Co-Simulation alone
        rows = [r for r in rows if "derivative" not in r]
    fmi2 = version == "2.0"
    root = ET.Element("fmiModelDescription", {"fmiVersion": version, **header})
    if fmi2:
        root.set("guid", token)
        root.set("variableNamingConvention", "flat")
        root.set("numberOfEventIndicators", "0")
    else:
        root.set("instantiationToken", token)
    state = "FMUstate" if fmi2 else "FMUState"
    common = {"modelIdentifier": identifier, f"canGetAndSet{state}": "false",
              f"canSerialize{state}": "false"}  # fmt: skip
    for kind in ("me", "cs"):
        if kind not in interfaces:
            continue
        element = ET.SubElement(root, "ModelExchange" if kind == "me" else "CoSimulation",
                                dict(common))  # fmt: skip
        if kind == "cs":
            element.set("canHandleVariableCommunicationStepSize", "true")
        if kind == "me":
            element.set("completedIntegratorStepNotNeeded" if fmi2 else
                        "needsCompletedIntegratorStep", "true" if fmi2 else "false")  # fmt: skip
        if fmi2:
            source_files = ET.SubElement(element, "SourceFiles")
            for name in C_SOURCES[version]:
                ET.SubElement(source_files, "File", {"name": name})
    definitions = ET.SubElement(root, "UnitDefinitions")
    definitions.extend(units)
    ET.SubElement(root, "DefaultExperiment", experiment)
    if fmi2:
        tool = ET.SubElement(ET.SubElement(root, "VendorAnnotations"), "Tool",
                             {"name": "fdident"})  # fmt: skip
        vendor = ET.SubElement(tool, "Annotation", {"type": "org.fdident.provenance"})
        for tag, attributes in annotations.items():
            ET.SubElement(vendor, tag, attributes)
    model_variables = ET.SubElement(root, "ModelVariables")
    index = {}  # FMI 2.0 refers to variables by 1-based index, FMI 3.0 by value reference
    if not fmi2:
        ET.SubElement(model_variables, "Float64", {"name": "time", "valueReference": str(VR_TIME),
                      "causality": "independent", "variability": "continuous",
                      "description": "simulation time"}).set("unit", "s")  # fmt: skip
    for row in rows:
        attributes = {"name": row["name"], "valueReference": str(row["vr"]),
                      "description": row["description"], "causality": row["causality"],
                      "variability": row["variability"]}  # fmt: skip
        if "initial" in row:
            attributes["initial"] = row["initial"]
        if fmi2:
            variable = ET.SubElement(model_variables, "ScalarVariable", attributes)
            real = ET.SubElement(variable, "Real", row["real"])
            index[row["name"]] = str(len(index) + 1)
        else:
            variable = ET.SubElement(model_variables, "Float64", {**attributes, **row["real"]})
            index[row["name"]] = str(row["vr"])
        if "derivative" in row:
            (real if fmi2 else variable).set("derivative", index[row["derivative"]])
    structure = ET.SubElement(root, "ModelStructure")
    states = [index[r["name"]] for r in rows if r.get("state")]
    # The outputs depend on the states and on the inputs in ``direct`` (seal friction's
    # velocity); the paper's damper has no direct feedthrough.
    output_rows = [r for r in rows if r["causality"] == "output"]
    depends = {index[r["name"]]: " ".join((states if "me" in interfaces else [])
                                          + [index[i] for i in direct.get(r["name"], [])])
               for r in output_rows}  # fmt: skip
    outputs = [index[r["name"]] for r in output_rows]
    derivatives = [index[r["name"]] for r in rows if "derivative" in r]
    if fmi2:
        for tag, refs, dependencies in (("Outputs", outputs, depends), ("Derivatives",
                                        derivatives, None), ("InitialUnknowns",
                                        outputs + derivatives, None)):  # fmt: skip
            if not refs:
                continue
            group = ET.SubElement(structure, tag)
            for ref in refs:
                unknown = ET.SubElement(group, "Unknown", {"index": ref})
                if dependencies is not None:
                    unknown.set("dependencies", dependencies[ref])
    else:
        for ref in outputs:
            ET.SubElement(structure, "Output",
                          {"valueReference": ref, "dependencies": depends[ref]})  # fmt: skip
        for ref in derivatives:
            ET.SubElement(structure, "ContinuousStateDerivative", {"valueReference": ref})
        for ref in outputs + derivatives:
            ET.SubElement(structure, "InitialUnknown", {"valueReference": ref})
        annotation = ET.SubElement(ET.SubElement(root, "Annotations"), "Annotation",
                                   {"type": "org.fdident.provenance"})  # fmt: skip
        for tag, attributes in annotations.items():
            ET.SubElement(annotation, tag, attributes)
    tree = ET.ElementTree(root)
    ET.indent(tree, space="    ")
    return tree


def check_sources(folder: Path, provided=()) -> None:
    """Refuse sources that ``#include "..."`` a header the folder does not hold (beyond the
    ``provided`` headers, which the importing tool supplies)."""
    import re

    for path in folder.iterdir():
        if path.suffix not in (".c", ".h"):
            continue
        for name in re.findall(r'^\s*#\s*include\s*"([^"]+)"', path.read_text(), re.M):
            if name not in provided and not (folder / name).is_file():
                raise ExportError(f"the FMU source {path.name} includes {name}, which is missing")
