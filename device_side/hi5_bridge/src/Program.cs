// Hi5 bridge: the program. Serves the bridge protocol on TCP (one client at a time) and calls
// the glove's vibration motor: the vendor SDK (--motor sdk, a build with -define:HI5_SDK) or
// a simulated one (--motor sim, the default in builds without the SDK).
//
// stdout, one line each: "LISTEN <port>" once listening, then the trace: "SDK <t> <hand> <ms>"
// for every motor call, "RELEASE <t> <hand>", "CONNECT <t>", "DISCONNECT <t>", "TIME <t>".
// stdin (tests, optional): "time <s>" sets the clock of --external-clock and runs what is
// due; "fail <hand> <n>" makes the simulated motor's next n calls fail (sdk_error).
using System;
using System.Collections.Generic;
using System.Globalization;
using System.Net;
using System.Net.Sockets;
using System.Threading;

namespace Semgpbd.Hi5Bridge
{
    public static class Program
    {
        static readonly object gate = new object();
        static volatile bool stop;
        static IClock clock;

        static void Out(string line)
        {
            lock (Console.Out)
            {
                Console.Out.Write(line + "\n");
                Console.Out.Flush();
            }
        }

        static string T() { return clock.Now().ToString("0.000###", CultureInfo.InvariantCulture); }

        static int Usage(string why)
        {
            Console.Error.WriteLine("hi5-bridge: " + why);
            Console.Error.WriteLine("usage: hi5-bridge [--bind ADDR] [--port N] [--motor sim|sdk] [--hands left,right]\n"
                + "                  [--max-rate-hz R] [--rate-tolerance-ms MS] [--model S] [--firmware S] [--serial S]\n"
                + "                  [--external-clock] [--protocol N]");
            return 2;
        }

        public static int Main(string[] args)
        {
            string bind = "127.0.0.1", motorKind = "sim", model = "Noitom Hi5 (simulated)", firmware = "sim-1.0",
                   serial = "HI5-SIM-0001";
            int port = Protocol.DefaultPort, reportProtocol = Protocol.Version;
            double rate = 1.0, tolMs = 50;
            bool external = false;
            var hands = new List<Hand> { Hand.Left, Hand.Right };
            for (int i = 0; i < args.Length; i++)
            {
                string a = args[i];
                string v = i + 1 < args.Length ? args[i + 1] : null;
                if (a == "--external-clock") { external = true; continue; }
                if (v == null) return Usage(a + " needs a value");
                i++;
                switch (a)
                {
                    case "--bind": bind = v; break;
                    case "--port":
                        if (!int.TryParse(v, NumberStyles.None, CultureInfo.InvariantCulture, out port) || port > 65535)
                            return Usage("--port must be an integer in [0, 65535]");
                        break;
                    case "--motor": motorKind = v; break;
                    case "--hands":
                        hands.Clear();
                        foreach (string h in v.Split(','))
                        {
                            if (h == "left") hands.Add(Hand.Left);
                            else if (h == "right") hands.Add(Hand.Right);
                            else if (h != "") return Usage("--hands takes left and/or right, got " + h);
                        }
                        break;
                    case "--max-rate-hz":
                        if (!double.TryParse(v, NumberStyles.Float, CultureInfo.InvariantCulture, out rate) || !(rate > 0 && rate <= 1000))
                            return Usage("--max-rate-hz must be a number in (0, 1000]");
                        break;
                    case "--rate-tolerance-ms":
                        if (!double.TryParse(v, NumberStyles.Float, CultureInfo.InvariantCulture, out tolMs) || !(tolMs >= 0 && tolMs < 1000.0 / rate))
                            return Usage("--rate-tolerance-ms must be a number in [0, 1000/max-rate-hz)");
                        break;
                    case "--model": model = v; break;
                    case "--firmware": firmware = v; break;
                    case "--serial": serial = v; break;
                    case "--protocol":
                        if (!int.TryParse(v, NumberStyles.None, CultureInfo.InvariantCulture, out reportProtocol))
                            return Usage("--protocol must be a non-negative integer");
                        break;
                    default: return Usage("unknown option " + a);
                }
            }
            var ext = external ? new ExternalClock() : null;
            clock = external ? (IClock)ext : new MonotonicClock();
            IHi5Motor motor;
            SimulatedMotor sim = null;
            if (motorKind == "sim")
            {
                sim = new SimulatedMotor(hands, model, firmware, serial);
                sim.OnCall = (h, ms) => Out("SDK " + T() + " " + Protocol.HandName(h) + " " + ms);
                motor = sim;
            }
            else if (motorKind == "sdk")
            {
#if HI5_SDK
                motor = new Hi5SdkMotor();
#else
                return Usage("this build has no vendor SDK binding (build with -define:HI5_SDK, see README)");
#endif
            }
            else return Usage("--motor must be sim or sdk");

            var bridge = new Bridge(motor, clock, rate, tolMs / 1000.0) { ReportedProtocol = reportProtocol };
            bridge.Trace = line => Out(line.StartsWith("RELEASE") ? "RELEASE " + T() + line.Substring(7) : line);
            IPAddress addr;
            if (!IPAddress.TryParse(bind, out addr)) return Usage("--bind must be an IP address, got " + bind);
            var listener = new TcpListener(addr, port);
            try
            {
                listener.Start(1);
            }
            catch (SocketException e)
            {
                Console.Error.WriteLine("hi5-bridge: cannot listen on " + bind + ":" + port + ": " + e.Message);
                return 1;
            }
            Console.CancelKeyPress += (s, e) => { e.Cancel = true; stop = true; };
            // ending any other way (console closed, service stop): still leave no motor running
            AppDomain.CurrentDomain.ProcessExit += (s, e) => { lock (gate) bridge.Release(); };
            var control = new Thread(() => Control(ext, sim, bridge)) { IsBackground = true };
            control.Start();
            Out("LISTEN " + ((IPEndPoint)listener.LocalEndpoint).Port);
            Serve(listener, bridge);
            lock (gate) bridge.Release();
            listener.Stop();
            return 0;
        }

        static void Control(ExternalClock ext, SimulatedMotor sim, Bridge bridge)
        {
            string line;
            while ((line = Console.In.ReadLine()) != null)
            {
                string[] w = line.Trim().Split(' ');
                double t;
                int n;
                if (w.Length == 2 && w[0] == "time" && ext != null
                    && double.TryParse(w[1], NumberStyles.Float, CultureInfo.InvariantCulture, out t))
                {
                    lock (gate)
                    {
                        ext.Set(t);
                        bridge.Tick();
                    }
                    Out("TIME " + w[1]);
                }
                else if (w.Length == 3 && w[0] == "fail" && sim != null && (w[1] == "left" || w[1] == "right")
                         && int.TryParse(w[2], out n))
                {
                    sim.FailNext(w[1] == "left" ? Hand.Left : Hand.Right, n);
                    Out("FAIL " + w[1] + " " + n);
                }
                else if (w.Length > 0 && w[0] != "")
                {
                    Out("CONTROL? " + line.Trim());
                }
            }
        }

        static void Serve(TcpListener listener, Bridge bridge)
        {
            Socket client = null;
            var splitter = new LineSplitter();
            var buf = new byte[4096];
            while (!stop)
            {
                double wait;
                lock (gate) wait = bridge.UntilNext();
                int us = (int)(Math.Min(wait, 0.1) * 1e6);
                var read = new List<Socket> { client ?? listener.Server };
                Socket.Select(read, null, null, Math.Max(us, 1000));
                lock (gate) bridge.Tick();
                if (read.Count == 0) continue;
                if (client == null)
                {
                    client = listener.AcceptSocket();
                    client.NoDelay = true;
                    splitter.Reset();
                    Out("CONNECT " + T());
                    continue;
                }
                int n;
                try { n = client.Receive(buf); }
                catch (SocketException) { n = 0; }
                if (n == 0)
                {
                    Drop(ref client, bridge);
                    continue;
                }
                splitter.Feed(buf, n);
                while (client != null)
                {
                    string reply;
                    byte[] line;
                    try
                    {
                        line = splitter.Next();
                    }
                    catch (BadRequest e)
                    {
                        line = null;
                        reply = Protocol.Error(null, "bad_request", e.Message);
                        if (!Send(client, reply)) Drop(ref client, bridge);
                        continue;
                    }
                    if (line == null) break;
                    try
                    {
                        lock (gate) reply = bridge.Handle(line);
                    }
                    catch (Exception e) // a bug must not take the bridge (and the glove) down
                    {
                        reply = Protocol.Error(null, "bad_request", "hi5-bridge internal error: " + e.GetType().Name
                                               + ": " + e.Message);
                        Console.Error.WriteLine("hi5-bridge: " + e);
                    }
                    if (!Send(client, reply)) Drop(ref client, bridge);
                }
            }
            if (client != null) client.Close();
        }

        static bool Send(Socket s, string line)
        {
            try
            {
                s.Send(System.Text.Encoding.ASCII.GetBytes(line));
                return true;
            }
            catch (SocketException)
            {
                return false;
            }
        }

        static void Drop(ref Socket client, Bridge bridge)
        {
            try { client.Close(); } catch (SocketException) { }
            client = null;
            lock (gate) bridge.Release(); // a client that went cannot leave the motor buzzing
            Out("DISCONNECT " + T());
        }
    }
}
