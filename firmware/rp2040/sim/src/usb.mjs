// The USB host in front of the image's CDC-ACM port: rp2040js's CDC host class enumerates the
// device (addresses it, reads its descriptors, configures it, raises DTR and RTS), then carries
// bytes both ways. Bytes from the host wait in a queue here and go into the host's FIFO as room
// frees, all at once rather than one per call: upstream's `sendSerialByte` completes a pending OUT
// transfer on its first byte, which would cut every frame into a 1-byte packet and the rest.
import { USBCDC } from 'rp2040js';

export class UsbHost {
  /**
   * @param onData bytes the device sent (Uint8Array)
   * @param onConfigured the device is enumerated and configured
   */
  constructor(mcu, { onData, onConfigured }) {
    this.cdc = new USBCDC(mcu.usbCtrl);
    this.queue = [];
    this.configured = false;
    this.cdc.onDeviceConnected = () => {
      this.configured = true;
      onConfigured?.();
    };
    this.cdc.onSerialData = (b) => onData(b);
  }

  /** Queues bytes for the device's OUT endpoint. */
  send(bytes) {
    for (const b of bytes) this.queue.push(b);
  }

  get pending() {
    return this.queue.length;
  }

  /** Moves what fits into the host's FIFO and completes an OUT transfer the device has armed. */
  pump() {
    const fifo = this.cdc.txFIFO;
    if (!this.configured || this.queue.length === 0) return;
    const room = fifo.size - fifo.itemCount;
    if (room <= 0) return;
    for (const b of this.queue.splice(0, room)) fifo.push(b);
    if (this.cdc.pendingReadSize != null) {
      const size = this.cdc.pendingReadSize;
      this.cdc.pendingReadSize = null;
      this.cdc.completeRead(size);
    }
  }
}
