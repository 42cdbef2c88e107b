"""Queries, one module per aggregate. Functions take a ``Session`` and never commit (the unit
of work does); every SQL statement of the services and jobs lives here.

- :mod:`.wheels` — wheel positions and re-profiling events;
- :mod:`.profiles`, :mod:`.recordings` — the measurements (withdrawn ones, ``withdrawn_at``
  set, stay in their tables but are left out of every list, "latest" and health query;
  ``get_profile``/``get_recording`` still return them);
- :mod:`.measurements` — queries across both kinds (the upload context, mileage neighbours);
- :mod:`.samples` — a record's samples (its row or its sample file), files rows name;
- :mod:`.trainsets` — trainset type and depot;
- :mod:`.health`, :mod:`.forecasts`, :mod:`.jobs`, :mod:`.keys`, :mod:`.audit`;
- :mod:`.signin` — used one-time sign-in links, dashboard sessions.
- :mod:`.calendar` — when wheels were last measured.
- :mod:`.shape_choices` — the fleet's choices of growth shapes (append-only).

Every name is also importable from this package (``from app.db import repositories as
repo; repo.latest_state(...)``), as before the split.
"""

from __future__ import annotations

import numpy as np

from app.db.repositories.audit import *  # noqa: F403
from app.db.repositories.calendar import *  # noqa: F403
from app.db.repositories.forecasts import *  # noqa: F403
from app.db.repositories.health import *  # noqa: F403
from app.db.repositories.jobs import *  # noqa: F403
from app.db.repositories.keys import *  # noqa: F403
from app.db.repositories.measurements import *  # noqa: F403
from app.db.repositories.profiles import *  # noqa: F403
from app.db.repositories.recordings import *  # noqa: F403
from app.db.repositories.requeue import *  # noqa: F403
from app.db.repositories.samples import *  # noqa: F403
from app.db.repositories.shape_choices import *  # noqa: F403
from app.db.repositories.signin import *  # noqa: F403
from app.db.repositories.trainsets import *  # noqa: F403
from app.db.repositories.wheels import *  # noqa: F403
from app.db.repositories.wheels import _KEY_RE  # noqa: F401


def as_float_array(x) -> np.ndarray:
    return np.asarray(x, dtype=float)
