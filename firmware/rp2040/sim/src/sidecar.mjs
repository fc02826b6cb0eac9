// The USB cable: `tworotor rig-sidecar` (crates/tworotor-rig/src/sidecar.rs) holds the
// pseudo-terminal that the host opens and relays it as lines: `ready SLAVE` once, first; `rx HEX`
// (host to device); `tx HEX` from here (device to host).
import { spawn } from 'node:child_process';
import { createInterface } from 'node:readline';

export class Sidecar {
  /**
   * @param tworotor the `tworotor` binary
   * @param link the symlink the host opens
   * @param onRx bytes the host wrote (Uint8Array)
   * @param onExit the sidecar ended (a message)
   */
  constructor({ tworotor, link, onRx, onExit }) {
    this.closing = false;
    this.child = spawn(tworotor, ['rig-sidecar', '--link', link], {
      stdio: ['pipe', 'pipe', 'inherit'],
    });
    this.ready = new Promise((resolve, reject) => {
      this.onReady = resolve;
      this.child.on('error', (e) => reject(new Error(`cannot run ${tworotor} rig-sidecar: ${e.message}`)));
    });
    this.child.on('exit', (code, signal) => {
      if (!this.closing) onExit?.(`the rig sidecar exited (${signal ?? `code ${code}`})`);
    });
    // A harness that dies leaves the sidecar's stdin at EOF: it removes its link and ends.
    this.child.stdin.on('error', () => {});
    const lines = createInterface({ input: this.child.stdout });
    lines.on('line', (line) => {
      const [kind, arg] = line.split(' ');
      if (kind === 'rx') onRx?.(Buffer.from(arg, 'hex'));
      else if (kind === 'ready') this.onReady({ slave: arg });
      else onExit?.(`the rig sidecar said something unexpected: ${line}`);
    });
  }

  /** Bytes from the device to the host. */
  tx(bytes) {
    if (bytes.length) this.child.stdin.write(`tx ${Buffer.from(bytes).toString('hex')}\n`);
  }

  close() {
    this.closing = true;
    this.child.stdin.end();
  }
}
