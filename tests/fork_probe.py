"""`python -m tests.fork_probe ACTION...`: a service for the fork server's tests. It prints one
JSON line about itself (argv, ids, what was loaded before it ran, its stdin, a random number),
then does what it is told: ``exit N``, ``sleep`` (until signalled), ``stderr TEXT``."""
import json
import os
import random
import sys
import time

if __name__ == "__main__":
    print(json.dumps({"argv": sys.argv[1:], "pid": os.getpid(), "ppid": os.getppid(),
                      "pgid": os.getpgid(0), "sid": os.getsid(0), "name": __name__,
                      "preloaded": "scc.node" in sys.modules, "stdin": os.read(0, 16).decode(),
                      "random": random.random()}), flush=True)
    action = sys.argv[1:]
    if action[:1] == ["stderr"]:
        print(action[1], file=sys.stderr, flush=True)
    if action[:1] == ["sleep"]:
        time.sleep(60)
    sys.exit(int(action[1]) if action[:1] == ["exit"] else 0)
