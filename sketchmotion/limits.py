"""The budgets of everything a user hands the tool: named, documented, one place.

Every file sketchmotion reads is untrusted (a shared run folder, a manifest on a shared disk, a
model folder from elsewhere). Each format is read by one function that checks the sizes it is
about to commit to -- a file's length, an ``.npy`` member's declared shape, a video's frame size
from its container -- against these numbers BEFORE reading or decoding, and refuses with a
one-line :class:`~sketchmotion.errors.InputError` (CLI exit code 2) naming the limit:

* :mod:`sketchmotion.bounded_io`: regular files only (a FIFO or ``/dev/zero`` is refused, never
  waited on), size caps, JSON and ``.npz`` members checked from their headers;
* :mod:`sketchmotion.animation` (``animation.npz``), :mod:`sketchmotion.pipeline`
  (``generated.npz``), :mod:`sketchmotion.video_io` (GIF/MP4 targets and results),
  :mod:`sketchmotion.optim.config_check` (``config.json``), :mod:`sketchmotion.pretrained`
  (model folders), :mod:`sketchmotion.svg.objects` (objects files),
  :mod:`sketchmotion.evaluation.records` (manifests), :mod:`sketchmotion.runs.folder` (the run
  folder's own files).

The numeric ranges of ``config.json`` are those of the CLI's options (``--frames 2..128``,
``--size 8..2048``, ``--canvas 16..4096``, ``--seed`` a 32-bit unsigned integer, ...): a saved
config can hold nothing a command line could not have asked for. The memory numbers are chosen so
that an input under 1 MB can never make a run commit more than about 1 GB.
"""

from __future__ import annotations

MIB = 2**20

# ------------------------------------------------------------------------------ run settings (the CLI's ranges)
MIN_FRAMES = 2
"""Fewest frames of an animation a run makes (``--frames``'s minimum)."""
MAX_FRAMES = 128
"""Most frames of a run (``--frames``'s maximum), of a ``--target`` video (whose frame count a
run takes) and of an animation file read back; ModelScope was trained on 16-24."""
MIN_RENDER_SIZE = 8
"""Smallest side in px of the frames given to the guidance (``--size``'s minimum)."""
MAX_RENDER_SIZE = 2048
"""Largest side in px of the frames given to the guidance (``--size``'s maximum)."""
MIN_CANVAS = 16
"""Smallest canvas (px) a sketch is fitted into for a run (``animate --canvas``'s minimum)."""
MAX_CANVAS = 4096
"""Largest canvas (px) a sketch is fitted into for a run (``animate --canvas``'s maximum)."""
MAX_SEED = 2**32 - 1
"""Seeds are 0..2**32-1 (what every random generator involved takes without overflow)."""
MAX_TIMESTEP = 1000
"""``--t-max``'s maximum (``--t-min`` is below it): the 1000 training timesteps of the DDPM priors."""
MAX_SAMPLE_STEPS = 1000
"""``--sample-steps``'s maximum (``--method video``'s denoising steps)."""
MAX_MOTION_HIDDEN = 2048
"""Widest hidden layer of a motion network (``motion.hidden``; LiveSketch uses 128). A layer of
2048 x 2048 is 16 MB of float32 weights (48 MB with Adam's moments)."""
MAX_REFINE_STEPS = 1000
"""Most refinement-MLP updates per step (``optim.refine_steps``; the default is 1)."""

# ------------------------------------------------------------------------------ run folders
MAX_CHECKPOINT_BYTES = 64 * 1024 * MIB
"""A ``checkpoint.pt`` (the LiveSketch network of 1624 points with Adam's moments: ~640 MB). Only
the file kind really matters here: it is read with torch's weights-only loader, which takes tensors,
numbers, texts and containers and nothing else."""

# ------------------------------------------------------------------------------ small JSON files
MAX_CONFIG_BYTES = 1 * MIB
"""A run's ``config.json`` (a few kB as written)."""
MAX_OBJECTS_FILE_BYTES = 1 * MIB
"""An objects file (``--objects FILE.json``): a stroke list and prompts."""
MAX_MANIFEST_BYTES = 16 * MIB
"""A manifest of ``eval --manifest``, ``batch`` or ``ablate`` (~100 bytes a line: 160 k lines)."""
MAX_HISTORY_BYTES = 64 * MIB
"""A run's ``history.json`` (~300 bytes a step: 200 k steps)."""
MAX_RUN_LOG_BYTES = 64 * MIB
"""A run's ``attempts.jsonl`` and ``eval.json`` (a few hundred bytes an event)."""
MAX_MODEL_CONFIG_BYTES = 4 * MIB
"""Any JSON file of a model folder read by sketchmotion or by the loaders it calls
(``model_index.json``, ``config.json``, ``scheduler_config.json``, ``sketchmotion.json``,
a sharded weights index); the real ones are under 200 kB."""
MAX_TOKENIZER_BYTES = 64 * MIB
"""A tokenizer file of a model folder (``tokenizer.json``, ``vocab.json``, ``merges.txt``,
``spiece.model``; UMT5's ``tokenizer.json`` is 16 MB)."""
MAX_TRAIN_TIMESTEPS = 10_000
"""A model folder's ``num_train_timesteps`` (the scheduler allocates tables of this length; the
real priors have 1000)."""
MAX_MODEL_NUM_FRAMES = MAX_FRAMES
"""A model folder's ``sketchmotion.json`` ``num_frames`` (it becomes a run's default ``--frames``)."""
MAX_MODEL_FRAME_SIZE = MAX_RENDER_SIZE
"""A model folder's ``sketchmotion.json`` ``size`` (it becomes a run's default ``--size``)."""

# ------------------------------------------------------------------------------ animation files (.npz)
MAX_NPZ_BYTES = 1024 * MIB
"""An ``.npz`` file on disk (animation or generated clip)."""
MAX_NPZ_MEMBERS = 16
"""Arrays in one ``.npz`` (an animation has two, a generated clip one)."""
MAX_NPY_HEADER_BYTES = 10_000
"""An ``.npy`` member's header (numpy's own default limit for a safe parse)."""
MAX_ANIMATION_POINTS = 800_000
"""Control points of one frame of an animation file: four per segment of the SVG reader's
200 000 (:data:`sketchmotion.svg.shapes.MAX_SEGMENTS`)."""
MAX_ANIMATION_POINT_FRAMES = 2**24
"""Control points over all frames of an animation file (``F x P``; 128 MB of float32 x, y)."""
MAX_ANIMATION_HEADER_CHARS = 32 * MIB
"""Characters of an animation file's JSON header (the sketch, fps and metadata; 128 MB as
numpy stores it, four bytes a character)."""
MAX_ANIMATION_CANVAS = 16384
"""The canvas (px) an animation file may record (``inspect --canvas``'s maximum)."""
MIN_FPS = 0.1
"""Slowest playback an animation file or config may record (``--fps``'s minimum)."""

# ------------------------------------------------------------------------------ videos (GIF/MP4 targets and results)
MAX_VIDEO_FILE_BYTES = 1024 * MIB
"""A GIF or video file on disk."""
MAX_VIDEO_FRAME_PIXELS = 3840 * 2160
"""Pixels of one frame (a GIF's logical screen, a video's frame size): 4K UHD."""
MAX_VIDEO_PIXELS = 2**26
"""Pixels of all the frames decoded from one file (width x height x frames): 201 MB as RGB,
e.g. 24 frames of 1920 x 1080 or 128 of 724 x 724."""
MAX_VIDEO_FRAMES = MAX_FRAMES
"""Frames decoded from one file: a ``--target`` video sets a run's frame count, so the run's cap
applies to it."""

# ------------------------------------------------------------------------------ what the tool writes and names
MAX_RASTER_PIXELS = 8192 * 8192
"""Most pixels (width x height) resvg is asked for in one render: a square drawing at the widest
export size the options accept (``writers.options.MAX_SIZE``). resvg allocates the whole pixmap
at once (4 bytes a pixel, ~270 MB here) and aborts the process when it cannot, so a larger frame
(a drawing far taller than wide, an absurd size) is refused before rendering."""
MAX_FRAME_ASPECT = 32.0
"""Largest ratio of the longer to the shorter side of a document's frame (its width x height, else
its viewBox). Raster exports follow that frame: a viewBox 1e6 times as tall as wide would ask
resvg for a 512 x 5e8 px pixmap (and the drawing would fill a sliver of the square canvas). At
this limit a 512 px wide export is 16384 px tall."""
MAX_RUN_NAME_BYTES = 255
"""Longest run name in UTF-8 bytes: one folder name (``NAME_MAX`` of the common file systems)."""
MAX_FPS = 240.0
"""Highest frame rate an output is resampled to (``--fps``): above any display's refresh rate."""
