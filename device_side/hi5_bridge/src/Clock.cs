// Hi5 bridge: where time comes from (s). The bridge logic never reads the wall clock itself.
using System.Diagnostics;

namespace Semgpbd.Hi5Bridge
{
    public interface IClock
    {
        double Now();
    }

    /// <summary>Monotonic real time.</summary>
    public sealed class MonotonicClock : IClock
    {
        readonly Stopwatch sw = Stopwatch.StartNew();
        public double Now() { return sw.Elapsed.TotalSeconds; }
    }

    /// <summary>Time set from outside (tests drive the bridge on a simulated clock).</summary>
    public sealed class ExternalClock : IClock
    {
        double now;
        readonly object gate = new object();
        public double Now() { lock (gate) return now; }
        public void Set(double t) { lock (gate) now = t; }
    }
}
