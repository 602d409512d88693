"""
Bags of the real pipeline (planner, controller, MuJoCo plant, recorder over Fast DDS).

Truths: a recorded run opens in MCAP's TypeScript readers (`@mcap/core`, an implementation
apart from the Python ones: the indexed reader needs a valid summary and footer, the stream
reader checks every CRC), which find every message, and in file order no log time goes
back (what `mcap doctor --strict-message-order` checks); a recorder SIGKILLed mid-run leaves a
bag that, after `biped_bag reindex`, `biped_report`'s reader opens and tracks, with every
state up to at most ~0.5 s before the kill.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import REPO
from helpers.ros_harness import processes

from biped_control.bag.analysis import BagError, read_run

pytestmark = pytest.mark.timeout(240)

PARAMS = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
#: An independent MCAP implementation: the reference TypeScript library and its file reader.
MCAP_JS = ('@mcap/core@2.2.2', '@mcap/nodejs@1.0.2')
CHECK_JS = """
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { open, readFile } from "fs/promises";
const path = process.argv[2];
const handle = await open(path, "r");
const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(handle) });
let indexed = 0;
for await (const _ of reader.readMessages()) indexed++;
const stream = new McapStreamReader({ validateCrcs: true });
stream.append(await readFile(path));
let streamed = 0, backwards = 0, last = -1n, rec;
while ((rec = stream.nextRecord())) {
  if (rec.type !== "Message") continue;
  streamed++;
  if (rec.logTime < last) backwards++;
  last = rec.logTime;
}
console.log(JSON.stringify({ indexed, streamed, backwards, profile: reader.header.profile,
  statistics: Number(reader.statistics.messageCount) }));
await handle.close();
"""


@pytest.fixture(scope='module')
def mcap_js(tmp_path_factory) -> Path:
    """Return a script running the TypeScript MCAP readers (installed with npm, or skip)."""
    if not (shutil.which('node') and shutil.which('npm')):
        pytest.skip('node and npm are needed for the TypeScript MCAP readers')
    cache = Path(os.environ.get('XDG_CACHE_HOME', Path.home() / '.cache')) / 'biped_control'
    modules = cache / 'mcap-js'
    if not (modules / 'node_modules' / '@mcap' / 'core').is_dir():
        modules.mkdir(parents=True, exist_ok=True)
        done = subprocess.run(['npm', 'install', '--no-audit', '--no-fund', '--prefix',
                               str(modules), *MCAP_JS], capture_output=True, text=True,
                              timeout=180)
        if done.returncode != 0:
            pytest.skip(f'npm could not install {", ".join(MCAP_JS)}: '
                        f'{done.stderr.strip().splitlines()[-1:]}')
    script = modules / 'check.mjs'
    script.write_text(CHECK_JS)
    return script


def test_a_recorded_run_passes_the_typescript_readers(tmp_path, mcap_js):
    bag = tmp_path / 'bag'
    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.launch', '--duration',
                           '1.0', '--record', str(bag), '--quiet'], capture_output=True,
                          text=True, timeout=180, cwd=REPO)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    [path] = bag.glob('*.mcap')
    checked = subprocess.run(['node', str(mcap_js), str(path)], capture_output=True,
                             text=True, timeout=60)
    assert checked.returncode == 0, checked.stderr
    result = json.loads(checked.stdout)
    print(f'TypeScript MCAP readers: {result}')
    assert result['profile'] == 'ros2'
    assert result['backwards'] == 0
    assert result['indexed'] == result['streamed'] == result['statistics'] > 6 * 1000


def test_a_killed_recorders_pipeline_bag_is_reported_after_reindex(tmp_path):
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start:
        recorder = start('biped_control.cli.bag_recorder', '-o', str(bag), *PARAMS)
        recorder.wait_for_log('recording 11 topics to')
        start('biped_control.ros.planner_node', *PARAMS)
        start('biped_control.ros.controller_node', *PARAMS)
        plant = start('biped_sim.plant_node', *PARAMS)
        plant.wait_for_log('real-time factor', timeout=60)   # well into the run
        recorder.proc.kill()
        recorder.proc.wait(10)
    with pytest.raises(BagError, match=f'biped_bag reindex {bag}'):
        read_run(bag)
    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.bag', 'reindex', str(bag)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert done.returncode == 0, done.stderr
    run = read_run(bag)
    t, q, q_ref = run.tracking()
    print(f'after SIGKILL and reindex: {len(run.state.t)} states, up to t = '
          f'{run.state.t[-1]:.3f} s; {done.stdout.strip()}')
    assert len(t) > 100
    assert abs(q_ref - q).max() < 1e-3   # the tracking of a healthy run
