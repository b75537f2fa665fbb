"""The toy text-to-video prior: its vocabulary (:mod:`.vocabulary`), synthetic clips (:mod:`.data`),
training (:mod:`.train`, ``python -m sketchmotion.testing train-toy-prior``) and the check that it
has learned its prompts (:mod:`.check`). Its weights ship in ``sketchmotion/pretrained/toy_model``
(``--model toy``, see :mod:`sketchmotion.pretrained.toy`)."""
