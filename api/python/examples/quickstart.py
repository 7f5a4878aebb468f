# Submit a bundled scene, stream it live, download the run file, plot the probes to a PNG.
import matplotlib; matplotlib.use("Agg"); import matplotlib.pyplot as plt
from sphonic_client import Client
run = Client().submit("sph-pulse-1d")                   # $SPHONIC_SERVER or :8080
frames = [f for f in run.stream()]                      # live; resumes itself if dropped
print(run.state, len(frames), "frames, seq", frames[0].seq, "to", frames[-1].seq)
for name, s in run.probes(run.download("pulse.mcap")).items():
    plt.plot(s["t"] * 1e3, s["pressure"], label=name)
plt.xlabel("t, ms"); plt.ylabel("p - p0, Pa"); plt.legend(); plt.savefig("pulse.png")
