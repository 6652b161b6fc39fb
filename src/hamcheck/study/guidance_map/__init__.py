"""The guidance map: the guided / unguided ratios over base models of graded error and
energies of graded error (``hamcheck bench guidance-map``; docs/results.md, "When guidance
pays").

- ``grid``: the models, energies and guidance settings, and the eval runs they make (pure);
- ``measure``: runs those evals (resumably), the energies' accuracy and the candidates'
  ranking;
- ``points``: one point per (model, energy, setting, policy, length) from the runs;
- ``rule``: the verdict of each point and the rule a user can apply;
- ``figure``: the figure ``guidance-map-ARM.png``.
"""
