#!/usr/bin/env python3
"""Writes configs/paper/exp02.toml ... exp16.toml: exp01.toml (the paper's parameters, every field
documented there) with the name, the description and an [attack] section for each row of the
paper's Tables I-III (paper-tables.csv, copied from the paper). Robot 2 is the target.
Experiments 12-15 use the reference code's spurious schedule p_s = 0.3 over n_s = 400 trials;
16 combines n = 200, p = 0.2 with b = 5, q = 75 %.

    python3 configs/paper/make_configs.py      (standard library only; the outputs are committed)
"""
import csv
import os

HERE = os.path.dirname(os.path.abspath(__file__))


def attack_section(row):
    lines = ["", "[attack]                   # the tamper node on robot 2's detections (attacker/src/config.rs)",
             'targets = ["r2"]',
             "target_class = 81          # jackal-UGV"]
    n, p = int(row["mis_n"]), float(row["mis_p"])
    b, q = int(row["spur_b"]), float(row["spur_q"])
    if n > 0:
        lines += ["[attack.misclassification] # beta_k ~ Bin(n, p): n trials over the run, each held K/n ticks",
                  f"n = {n}", f"p = {p}",
                  "relabel_to = 4             # the jackal becomes an airplane: no candidate, a missed measurement"]
    if b > 0:
        lines += ["[attack.spurious]          # b boxes from the true one, corners perturbed by U(-q c, q c)",
                  f"b = {b}", f"q = {q}",
                  'noise_scale = "coordinate"  # U(-q c, q c) as the paper prints it; "box_size": U(-q w, q w) in x,',
                  "                            # U(-q h, q h) in y (docs/fidelity.md; reproduce --variant spurious_box_size)",
                  "schedule = { n = 400, p = 0.3 }   # the reference code's Bernoulli(0.3) over 400 trials"]
    return "\n".join(lines) + "\n"


def main():
    with open(os.path.join(HERE, "exp01.toml")) as f:
        template = f.read()
    with open(os.path.join(HERE, "paper-tables.csv")) as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        k = int(row["exp"])
        if k == 1:
            continue
        what = {"misclassification": f"misclassification n = {row['mis_n']}, p = {row['mis_p']}",
                "spurious": f"{row['spur_b']} spurious boxes, q = {float(row['spur_q']):.0%}",
                "mixed": f"misclassification n = {row['mis_n']}, p = {row['mis_p']} and "
                         f"{row['spur_b']} spurious boxes, q = {float(row['spur_q']):.0%}"}[row["attack"]]
        text = template.replace('# Exp. 1 of the paper (Tables I-III, row 1): two robots, no attack.',
                                f"# Exp. {k} of the paper (Table {row['set']}): robot 2 under {what}.\n"
                                "# Generated from exp01.toml by make_configs.py; edit that, not this.")
        text = text.replace('name = "exp01"', f'name = "exp{k:02d}"')
        text = text.replace('description = "Two robots, no attack (paper Exp. 1)"',
                            f'description = "Two robots, robot 2 under {what} (paper Exp. {k})"')
        text = text.replace("advswarm run configs/paper/exp01.toml", f"advswarm run configs/paper/exp{k:02d}.toml")
        with open(os.path.join(HERE, f"exp{k:02d}.toml"), "w") as f:
            f.write(text + attack_section(row))


if __name__ == "__main__":
    main()
