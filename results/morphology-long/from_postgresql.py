"""How results/morphology-long/runs.sqlite was made: python3 results/morphology-long/from_postgresql.py OUT.sqlite, with
run B's PostgreSQL server on 127.0.0.1:5544 (user dexco, database postgres).

Copy run B's study from PostgreSQL into a runs.sqlite that `dexco report` and `dexco compare` read as a plain
run (study name ''), with the schema of a store dexco wrote itself."""
import json, sqlite3, subprocess, sys

out, study = sys.argv[1], "morphology-long"
template = "results/morphology/runs.sqlite"  # a store dexco wrote, for its schema; run from the repository

def pg(sql):
    text = subprocess.run(["psql", "-h", "127.0.0.1", "-p", "5544", "-U", "dexco", "postgres", "-At", "-c", sql],
                          check=True, capture_output=True, text=True).stdout
    return json.loads(text) if text.strip() else []

t = sqlite3.connect(template)
schema = [r[0] for r in t.execute("select sql from sqlite_master where sql is not null and name != 'sqlite_sequence'")]
version = t.execute("pragma user_version").fetchone()[0]
db = sqlite3.connect(out)
for s in schema:
    db.execute(s)
db.execute(f"pragma user_version = {version}")
rows = pg(f"select coalesce(json_agg(e order by e.id), '[]') from evaluations e where study = '{study}'")
meta = pg(f"select coalesce(json_agg(m), '[]') from meta m where study = '{study}'")
cols = [c[1] for c in t.execute("pragma table_info(evaluations)")]
for r in rows:
    r["study"] = ""
    db.execute(f"insert into evaluations ({','.join(cols)}) values ({','.join('?' * len(cols))})",
               [r[c] for c in cols])
for m in meta:
    db.execute("insert into meta (study, key, value) values ('', ?, ?)", (m["key"], m["value"]))
db.commit()
print(f"{out}: {len(rows)} evaluations, {len(meta)} meta entries, user_version {version}")
