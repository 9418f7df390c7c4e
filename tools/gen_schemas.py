"""Regenerate protocols/schemas/*.json (the published contract) from the message dataclasses."""
import json
from pathlib import Path

import thermalsim.protocols as p
from thermalsim.protocols import json_schema, message_types

folder = Path(p.__file__).parent / "schemas"
folder.mkdir(exist_ok=True)
for name, cls in message_types().items():
    (folder / f"{name}.json").write_text(json.dumps(json_schema(cls), indent=2, sort_keys=True) + "\n")
print(f"wrote {len(message_types())} schemas to {folder}")
