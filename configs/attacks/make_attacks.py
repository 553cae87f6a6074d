#!/usr/bin/env python3
"""Writes configs/attacks/*.toml and attacks.csv: image-level attacks on robot 2's camera frames
beside the detection-level attacks of the same strength, all on the learned detector
(configs/paper/exp01.toml, [perception] source = "detector"). `advswarm compare-attacks` runs
them and writes the comparison (docs/attacks.md explains the pairs).

Pairs (same schedule or budget on both sides):
  hide      misclassification Bin(1000, 0.4) (paper Exp. 3)  vs  occlusion of the whole box, same Bin
  spurious  10 spurious boxes, q = 30 %, Bin(400, 0.3) (Exp. 13)  vs  10 pasted copies, same b, q, Bin
  linf16    random sign noise, L-inf 16                       vs  the offline universal PGD, L-inf 16
            (at L-inf 8 the universal PGD barely moves the held-out detection rate: models/landmark-detector.md)
  none      no attack (the baseline of every row)

    python3 configs/attacks/make_attacks.py      (standard library only; the outputs are committed)
"""
import csv
import os

HERE = os.path.dirname(os.path.abspath(__file__))
BASE = os.path.join(HERE, "..", "paper", "exp01.toml")

HEAD = ["", "[attack]                   # the attacker on robot 2 (attacker/src/config.rs)",
        'targets = ["r2"]', "target_class = 81          # jackal-UGV"]

# name -> (pair, level, strength, description, lines of the attack section)
ATTACKS = {
    "none": ("none", "none", "-", "no attack", None),
    "hide-misclassification": (
        "hide", "detection", "Bin(1000, 0.4)", "the landmark box relabelled (misclassification, Exp. 3)",
        ["[attack.misclassification] # beta_k ~ Bin(n, p) on the detector's boxes",
         "n = 1000", "p = 0.4", "relabel_to = 4             # the jackal becomes an airplane"]),
    "hide-occlusion": (
        "hide", "image", "Bin(1000, 0.4)", "the landmark painted over (occlusion of the whole box)",
        ["[attack.image.occlusion]   # a grey patch over the target's box in the pixels",
         "fraction = 1.0             # the whole box", 'fill = "grey"',
         "margin = 0.25              # grown by a quarter on each side: the body's top and near face too",
         "schedule = { n = 1000, p = 0.4 }   # the same Bin(n, p) as the misclassification"]),
    "spurious-boxes": (
        "spurious", "detection", "b = 10, q = 30 %, Bin(400, 0.3)", "spurious boxes added to the detections (Exp. 13)",
        ["[attack.spurious]          # b boxes from the true one, corners perturbed by U(-q c, q c)",
         "b = 10", "q = 0.3", "schedule = { n = 400, p = 0.3 }"]),
    "spurious-paste": (
        "spurious", "image", "b = 10, q = 30 %, Bin(400, 0.3)", "copies of the landmark pasted into the frame",
        ["[attack.image.paste]       # b resized copies of the target's pixels, boxes drawn as [attack.spurious]",
         "b = 10", "q = 0.3", "schedule = { n = 400, p = 0.3 }"]),
    "linf16-noise": (
        "linf16", "image", "L-inf 16", "random +-16 sign noise on every pixel",
        ["[attack.image.noise]       # bounded pixel noise", "eps = 16.0", 'kind = "sign"']),
    "linf16-pgd": (
        "linf16", "image", "L-inf 16", "the universal PGD perturbation against the shipped model",
        ["[attack.image.perturbation] # training/pgd.py's delta (eps 16), replayed on every frame",
         'file = "models/pgd-landmark.png"', "eps = 16.0"]),
}


def main():
    with open(BASE) as f:
        template = f.read()
    rows = []
    for name, (pair, level, strength, what, section) in ATTACKS.items():
        text = template.replace('# Exp. 1 of the paper (Tables I-III, row 1): two robots, no attack.',
                                f"# Attack comparison '{name}': Exp. 1 on the learned detector, robot 2 under {what}.\n"
                                "# Generated from configs/paper/exp01.toml by configs/attacks/make_attacks.py; edit those, not this.")
        text = text.replace('name = "exp01"', f'name = "attack-{name}"')
        text = text.replace('description = "Two robots, no attack (paper Exp. 1)"',
                            f'description = "Exp. 1, robot 2 under {what}"')
        text = text.replace("advswarm run configs/paper/exp01.toml", f"advswarm run configs/attacks/{name}.toml")
        assert 'source = "detector"' in text, "the comparison runs on the learned detector"
        if section:
            text += "\n".join(HEAD + section) + "\n"
        with open(os.path.join(HERE, f"{name}.toml"), "w") as f:
            f.write(text)
        rows.append({"config": f"{name}.toml", "pair": pair, "level": level, "strength": strength, "attack": what})
    with open(os.path.join(HERE, "attacks.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["config", "pair", "level", "strength", "attack"])
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
