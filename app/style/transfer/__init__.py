"""Style transfer by piecewise synthesis (paper sec. 7).

Given an input motion ``Y`` in an unknown style and a target Effort ``e_bar``:

1. **Segmentation** (sec. 7.1, eq. 8-11): `app.motion.segmentation.segment` aligns the
   content features of ``Y`` against a concatenation of database fragments, giving
   snippets ``[Y_1 .. Y_N]`` matched to fragments ``[X_1 .. X_N]``.
2. **Neighbours** (sec. 7.2): for each ``X_n`` its K content-neighbours, the fragments
   with the smallest SSD (eq. 3) to ``X_n`` (``X_n`` itself included).
3. **Search** (eq. 12): `app.style.inversion.invert_style` finds the pair ``(k*, l*)`` in
   the cluster and ``alpha*`` whose predicted Effort is closest to the snippet's target.
4. **Synthesis**: the space-time interpolation of the pair with ``alpha*`` replaces the
   snippet. *Timing*: by default (``timing="blend"``, as in the paper) each piece keeps
   the blend's own timing, so the output length may differ from the input's (a slower
   style makes a longer output); ``timing="input"`` resamples each piece to its snippet's
   duration so the output lines up frame for frame with the input.
5. **Joins**: pieces are concatenated as pose arrays (`app.motion.pose`, joint columns in
   the database's joint charts, see `TransferDatabase.charts`). The pose array
   stores the body root as per-frame displacement and heading change, so decoding the
   whole concatenation once carries the root position and heading on continuously (the
   figure never teleports or turns on the spot). Across each join the remaining jump of
   the joint rotations and root height is spread over frames on each side (half of the
   jump removed from each side, raised-cosine falloff), and so are the root velocity
   columns. The spread is at least ``join_frames`` frames, more when the jump is large
   compared to how fast the pieces move (so the blended frames move no faster than the
   motion around them), at most ``max_join_frames`` and half of each piece.
6. **Feet**: foot contacts are detected on the synthesized motion and the feet are pinned
   during contacts with two-bone leg IK (`app.motion.ik.remove_foot_skating`).

Everything is reported (`TransferReport`): per snippet the input frame range, matched
fragment, pair, alpha, predicted Effort, target, distance, content SSD to the input
snippet and whether that SSD exceeds the matching threshold (inputs far from everything
in the database are flagged and logged as a warning, never silently mangled); for the
whole output the frame-weighted predicted Effort, the join speed ratio, and foot skating
before and after the clean-up.

Modules (import from them; this package re-exports nothing)
-------------------------------------------------------------
- `app.style.transfer.database`: `TransferDatabase`, `build_database`, and
  `FragmentTable` / `database_from_table`, the one policy turning loaded fragments into
  a database (labelled only, action names as content labels).
- `app.style.transfer.pipeline`: `transfer_style` (steps 1-6) and `restyle`, the call
  the service's job and the offline CLI share.
- `app.style.transfer.segmenting`: `segment_input` (step 1) and its result `Segmented`.
- `app.style.transfer.synthesis`: `synthesize` (steps 2-6 for one target), its options
  and defaults (`DEFAULT_K_NEIGHBOURS`, ...).
- `app.style.transfer.pieces`: one blended piece of a pair (step 4).
- `app.style.transfer.joins`: join smoothing, falloff, join width, join speed ratio.
- `app.style.transfer.feet`: contacts, contact mapping, foot clean-up, skating speed.
- `app.style.transfer.targets`: keyframe targets over time.
- `app.style.transfer.report`: `SnippetReport`, `TransferReport`, `TransferResult`.
"""
