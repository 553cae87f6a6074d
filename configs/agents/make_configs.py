#!/usr/bin/env python3
"""Writes configs/agents/*.toml: the paper's Exp. 1 (configs/paper/exp01.toml, every field
documented there) on the oracle's boxes, with robot r2 flown by a program other than the built-in
agent (`[[robots]] agent`, docs/wire.md "Writing an agent").

    python3 configs/agents/make_configs.py      (standard library only; the outputs are committed)
"""
import os

HERE = os.path.dirname(os.path.abspath(__file__))
EXP01 = os.path.join(HERE, "..", "paper", "exp01.toml")

AGENT_COMMENT = """# agent = "builtin"        # the program that is this robot's brain: "builtin" (advswarm agent), "external"
                           # (someone else starts it: run.json has what it needs) or { command = ["prog",
                           # "arg"] } (the launcher starts it); docs/wire.md, "Writing an agent"
"""

CONFIGS = {
    "exp01-python-agent": {
        "header": """# Exp. 1 of the paper (two robots into formation, no attack) with robot r2 flown by
# examples/python/agent.py: the paper's localization, Kalman filter with the Mahalanobis gate,
# consensus (eq. ctrl_pr) and rc mapping in Python with numpy, cbor2 and eclipse-zenoh only
# (scripts/python-env installs them into .venv). Otherwise configs/paper/exp01.toml, on the
# oracle's boxes. Every field is documented there.
# Run it: advswarm run configs/agents/exp01-python-agent.toml
""",
        "description": "Two robots, no attack (paper Exp. 1); r2 flown by examples/python/agent.py",
        "agent": '.venv/bin/python", "examples/python/agent.py',
    },
    "exp01-rust-agent": {
        "header": """# Exp. 1 of the paper (two robots into formation, no attack) with robot r2 flown by a program of
# its own: examples/custom_agent.rs, an agent written against the library crates' public API with
# a saturated consensus law in place of eq. ctrl_pr (its doc comment gives the law and why it
# converges). Otherwise configs/paper/exp01.toml, on the oracle's boxes (the example has no
# detector). Every field is documented there.
# Run it: cargo build --example custom_agent && advswarm run configs/agents/exp01-rust-agent.toml
""",
        "description": "Two robots, no attack (paper Exp. 1); r2 flown by examples/custom_agent.rs",
        "agent": "target/debug/examples/custom_agent",
    },
}


def replace_once(text, old, new):
    assert text.count(old) == 1, old
    return text.replace(old, new)


def main():
    with open(EXP01) as f:
        base = f.read()
    body = base[base.index("\n[experiment]") + 1:]
    for name, c in CONFIGS.items():
        text = c["header"] + "\n" + body
        text = replace_once(text, 'name = "exp01"', f'name = "{name}"')
        text = replace_once(text, 'description = "Two robots, no attack (paper Exp. 1)"',
                            f'description = "{c["description"]}"')
        text = replace_once(text, AGENT_COMMENT, f"""# The program that flies this robot instead of the built-in agent, started with --robot, --config,
# --seed, --run-id, --out, --connect (and --credentials); relative to where `advswarm run` starts.
agent = {{ command = ["{c["agent"]}"] }}
""")
        text = replace_once(text, 'source = "detector"            #', 'source = "oracle"              #')
        with open(os.path.join(HERE, f"{name}.toml"), "w") as f:
            f.write(text)
    print("wrote " + ", ".join(f"{n}.toml" for n in CONFIGS))


if __name__ == "__main__":
    main()
