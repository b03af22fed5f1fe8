"""A JSON-lines bot that plays HOLD until a tick, then misbehaves in one chosen way.

    python matrix_bot.py MODE FROM_TICK [PID_FILE]

MODE (what happens from tick FROM_TICK on):
  play        never misbehaves (the test kills it from outside)
  sleep       stops answering and sleeps forever
  spin        stops answering and spins a CPU forever
  exit        exits with status 3
  flood       writes 10 MB without a newline to stdout, every tick
  flood_lines writes 20,000 short junk lines to stdout, every tick
  flood_err   writes 256 KiB to stderr every tick (and answers)
  no_stdin    stops reading its input and writes a reply every 5 ms forever
  alloc       allocates 2 GiB (and touches it)
  alloc_children
              starts four children that each allocate and touch 200 MiB (under the address-space
              cap of each process) and then sleep, and waits for them: when one is killed (the
              memory cap of the bot's processes together), exits with status 5 saying so
  forkbomb    forks until fork fails; the children sleep.  A safety stop at 1,024 forks keeps this
              bot from hurting the machine if no process cap applies.
  daemon      starts a child that leaves the process group (setsid) and sleeps for a minute,
              writes its pid to PID_FILE, then exits with status 4
  fork_sleep  starts a child that sleeps for a minute, then stops answering and sleeps forever
"""

import json
import os
import sys
import time

mode, from_tick = sys.argv[1], int(sys.argv[2])
pid_file = sys.argv[3] if len(sys.argv) > 3 else None


def reply(units):
    sys.stdout.write(json.dumps({"actions": [0] * len(units)}) + "\n")
    sys.stdout.flush()


def misbehave(message):
    if mode == "sleep":
        time.sleep(3600)
    elif mode == "spin":
        while True:
            pass
    elif mode == "exit":
        print("matrix_bot: exiting on purpose", file=sys.stderr, flush=True)
        sys.exit(3)
    elif mode == "flood":
        sys.stdout.write("x" * 10_000_000)
        sys.stdout.flush()
    elif mode == "flood_lines":
        sys.stdout.write("junk\n" * 20_000)
        sys.stdout.flush()
    elif mode == "flood_err":
        sys.stderr.write(("e" * 1023 + "\n") * 256)
        sys.stderr.flush()
    elif mode == "no_stdin":
        while True:
            reply(message["units"])
            time.sleep(0.005)
    elif mode == "alloc":
        block = bytearray(2 << 30)
        block[::4096] = b"x" * len(block[::4096])
    elif mode == "alloc_children":
        for _ in range(4):
            if os.fork() == 0:
                block = bytearray(200 << 20)
                block[::4096] = b"x" * len(block[::4096])
                time.sleep(60)
                os._exit(0)
        _, status = os.wait()
        if os.WIFSIGNALED(status):
            print(f"matrix_bot: a child was killed by signal {os.WTERMSIG(status)}", file=sys.stderr, flush=True)
            sys.exit(5)
    elif mode == "forkbomb":
        forked = 0
        try:
            while forked < 1024:
                if os.fork() == 0:
                    time.sleep(60)
                    os._exit(0)
                forked += 1
        finally:
            print(f"matrix_bot: forked {forked} processes", file=sys.stderr, flush=True)
    elif mode == "daemon":
        child = os.fork()
        if child == 0:
            os.setsid()
            time.sleep(60)
            os._exit(0)
        with open(pid_file, "w") as out:
            out.write(str(child))
        sys.exit(4)
    elif mode == "fork_sleep":
        if os.fork() == 0:
            time.sleep(60)
            os._exit(0)
        time.sleep(3600)


for line in sys.stdin:
    message = json.loads(line)
    if message["type"] == "start":
        print(json.dumps({"type": "ready"}), flush=True)
    elif message["type"] == "observation":
        if message["tick"] >= from_tick and mode != "play":
            misbehave(message)
        reply(message["units"])
    elif message["type"] == "end":
        break
