"""The toy world's judges: a tiny CLIP and a tiny X-CLIP that score toy runs as the real ones score real runs.

The paper's table rests on two models: CLIP's sketch-to-video consistency (is it still the input
drawing?) and X-CLIP's text-to-video alignment (does it do what the prompt says?). The real
models know nothing of the toy world's 64 px clips and vocabulary, and a random tiny model prints
noise; these two are trained on the toy world's own synthetic clips (:mod:`.data`), from their own
seeds, on the toy prior's training drawings (its held-out drawings stay held out), never on
anything the prior made, so a run guided by the toy prior is marked by models that are not it.

* :mod:`.models`: the two networks (``CLIPModel``, ``XCLIPModel``, tiny configs), their
  processors and the folders they are written to (the real Hugging Face layouts);
* :mod:`.train`: ``python -m sketchmotion.testing train-toy-clip|train-toy-xclip OUT`` (seeded,
  logged, resumable);
* :mod:`.check`: what the tests and the training logs measure (X-CLIP top-1 over the vocabulary,
  CLIP's AUC of same against other drawing, its answer to a random non-rigid distortion).

The weights ship in ``sketchmotion/pretrained/toy_clip`` and ``toy_xclip``
(``--clip-model toy --xclip-model toy``, see :mod:`sketchmotion.pretrained.toy`).
"""
