// Hi5 bridge: the protocol's state machine, no I/O besides the motor. One instance serves
// one client connection at a time; the caller serialises calls (one lock).
using System;
using System.Collections.Generic;
using System.Globalization;
using System.Text;

namespace Semgpbd.Hi5Bridge
{
    public sealed class Bridge
    {
        public const string Name = "hi5-bridge 1.0";

        sealed class Duty
        {
            public int OnMs;
            public double PeriodS;
            public double Next;
        }

        readonly IHi5Motor motor;
        readonly IClock clock;
        readonly double maxRateHz;
        readonly double toleranceS;
        readonly Dictionary<Hand, double> lastCommand = new Dictionary<Hand, double>();
        readonly Dictionary<Hand, Duty> duty = new Dictionary<Hand, Duty>();
        /// <summary>The protocol version hello reports (tests set another to check clients refuse it).</summary>
        public int ReportedProtocol = Protocol.Version;
        /// <summary>Trace hook: "RELEASE hand" and similar lines, for the test harness.</summary>
        public Action<string> Trace = delegate { };

        /// <summary>maxRateHz: motor commands per second per hand the bridge accepts (the
        /// motor's limit, 1 Hz); toleranceS: how much sooner than 1/maxRateHz one may come
        /// (scheduling jitter of a client that keeps the limit).</summary>
        public Bridge(IHi5Motor motor, IClock clock, double maxRateHz = 1.0, double toleranceS = 0.05)
        {
            if (!(maxRateHz > 0 && maxRateHz <= 1000)) throw new ArgumentException("maxRateHz must be in (0, 1000]");
            if (!(toleranceS >= 0 && toleranceS < 1.0 / maxRateHz)) throw new ArgumentException("toleranceS must be in [0, 1/maxRateHz)");
            this.motor = motor;
            this.clock = clock;
            this.maxRateHz = maxRateHz;
            this.toleranceS = toleranceS;
        }

        /// <summary>One request line (without its LF) → its reply line (with LF).</summary>
        public string Handle(byte[] line)
        {
            Request r;
            try
            {
                r = Request.Decode(line);
            }
            catch (BadRequest e)
            {
                return Protocol.Error(e.Id, e.Error, e.Message);
            }
            if (r.Cmd == "hello") return Hello(r.Id);
            string hand = Protocol.HandName(r.Hand);
            if (!motor.IsConnected(r.Hand))
                return Protocol.Error(r.Id, "hand_not_connected", "no " + hand + " glove is paired");
            double now = clock.Now();
            double last;
            if (lastCommand.TryGetValue(r.Hand, out last))
            {
                double interval = now - last;
                if (!(interval >= 1.0 / maxRateHz - toleranceS)) // NaN refused too
                    return Protocol.Error(r.Id, "rate_limited", r.Cmd + " came "
                        + interval.ToString("0.000", CultureInfo.InvariantCulture) + " s after the previous command; the motor takes one per "
                        + (1.0 / maxRateHz).ToString("0.###", CultureInfo.InvariantCulture) + " s");
            }
            lastCommand[r.Hand] = now;
            try
            {
                duty.Remove(r.Hand); // every motor command ends a running duty cycle
                if (r.Cmd == "vibrate")
                {
                    motor.EnableVibration(r.Hand, r.Ms);
                }
                else if (r.Cmd == "duty")
                {
                    // round half to even, as the reference (Python's round) does
                    int on = (int)Math.Round(r.Duty * r.PeriodMs, MidpointRounding.ToEven);
                    motor.EnableVibration(r.Hand, on);
                    if (on > 0)
                        duty[r.Hand] = new Duty { OnMs = on, PeriodS = r.PeriodMs / 1000.0, Next = now + r.PeriodMs / 1000.0 };
                }
                else
                {
                    motor.EnableVibration(r.Hand, 0);
                }
            }
            catch (SdkError e)
            {
                return Protocol.Error(r.Id, "sdk_error", e.Message);
            }
            return Protocol.Ok(r.Id);
        }

        string Hello(long id)
        {
            var hands = new List<string>();
            foreach (Hand h in new[] { Hand.Left, Hand.Right })
                if (motor.IsConnected(h)) hands.Add(Json.Quote(Protocol.HandName(h)));
            var sb = new StringBuilder();
            sb.Append(",\"protocol\":").Append(ReportedProtocol);
            sb.Append(",\"bridge\":").Append(Json.Quote(Name));
            sb.Append(",\"model\":").Append(Json.Quote(motor.Model));
            sb.Append(",\"firmware\":").Append(Json.Quote(motor.Firmware));
            sb.Append(",\"serial\":").Append(Json.Quote(motor.Serial));
            sb.Append(",\"hands\":[").Append(string.Join(",", hands.ToArray())).Append(']');
            sb.Append(",\"max_rate_hz\":").Append(Json.Number(maxRateHz));
            return Protocol.Ok(id, sb.ToString());
        }

        /// <summary>Run the duty cycles that are due (call often; the program does after every
        /// wake-up). A cycle that fell behind by more than a period restarts from now.</summary>
        public void Tick()
        {
            double now = clock.Now();
            foreach (Hand h in new List<Hand>(duty.Keys))
            {
                Duty d = duty[h];
                if (now < d.Next) continue;
                d.Next = now - d.Next >= d.PeriodS ? now + d.PeriodS : d.Next + d.PeriodS;
                try
                {
                    motor.EnableVibration(h, d.OnMs);
                }
                catch (SdkError e)
                {
                    Trace("SDKERROR " + Protocol.HandName(h) + " " + e.Message);
                }
            }
        }

        /// <summary>Seconds until the next duty-cycle call (PositiveInfinity: none).</summary>
        public double UntilNext()
        {
            double now = clock.Now(), best = double.PositiveInfinity;
            foreach (Duty d in duty.Values) best = Math.Min(best, Math.Max(0.0, d.Next - now));
            return best;
        }

        /// <summary>The client went: stop every hand it commanded (the protocol's rule), forget
        /// its rate history.</summary>
        public void Release()
        {
            var hands = new List<Hand>(lastCommand.Keys);
            hands.Sort();
            foreach (Hand h in hands)
            {
                duty.Remove(h);
                try
                {
                    motor.EnableVibration(h, 0);
                }
                catch (SdkError e)
                {
                    Trace("SDKERROR " + Protocol.HandName(h) + " " + e.Message);
                }
                Trace("RELEASE " + Protocol.HandName(h));
            }
            lastCommand.Clear();
            duty.Clear();
        }
    }
}
