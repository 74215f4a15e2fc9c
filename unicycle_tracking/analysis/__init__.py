"""Reading runs back: bags, metrics, inspection, figures, reports and the paper's claims.

- `reader`: a recorded run recomputed through the core (load_run, RunData, TopicNames);
- `inspect`: metrics, bounds and loop health of a bag;
- `plots`: the paper-style figures;
- `report`: plain-text and JSON summaries;
- `jsonout`: strict JSON for --json (nan and inf as null);
- `reproduce`: the paper's four scenarios through the stack, REPORT.md.
"""

from __future__ import annotations
