// Hi5 bridge protocol, version 1 (docs/protocols/hi5-bridge.md): request checking and reply
// lines. The checks and their order follow the reference decoder (decode_request in
// plugins/semgpbd_vibro/hi5_protocol.py) so a client sees the same error for the same line.
using System;
using System.Collections.Generic;
using System.Text;

namespace Semgpbd.Hi5Bridge
{
    public enum Hand { Left, Right }

    public static class Protocol
    {
        public const int Version = 1;
        public const int DefaultPort = 7020;
        public const int MaxLineBytes = 1024;
        public const int MaxVibrateMs = 10000;
        public const int MinPeriodMs = 1000, MaxPeriodMs = 10000;
        public const long MaxId = 2147483647L;
        public static readonly string[] Commands = { "hello", "vibrate", "duty", "stop" };

        public static int ErrorCode(string error)
        {
            switch (error)
            {
                case "bad_request": return 1;
                case "unknown_command": return 2;
                case "bad_value": return 3;
                case "hand_not_connected": return 4;
                case "rate_limited": return 5;
                case "sdk_error": return 6;
                default: throw new ArgumentException("unknown error name " + error);
            }
        }

        public static string HandName(Hand h) { return h == Hand.Left ? "left" : "right"; }

        public static string IdText(long? id) { return id.HasValue ? id.Value.ToString() : "null"; }

        public static string Ok(long? id, string extra = "")
        {
            return "{\"id\":" + IdText(id) + ",\"ok\":true" + extra + "}\n";
        }

        public static string Error(long? id, string error, string message)
        {
            if (message.Length > 200) message = message.Substring(0, 200);
            return "{\"id\":" + IdText(id) + ",\"ok\":false,\"error\":" + Json.Quote(error) + ",\"code\":"
                + ErrorCode(error) + ",\"message\":" + Json.Quote(message) + "}\n";
        }
    }

    /// <summary>A request the bridge must refuse: the reply's error name and the id if known.</summary>
    public sealed class BadRequest : Exception
    {
        public readonly string Error;
        public readonly long? Id;
        public BadRequest(string message, string error = "bad_request", long? id = null) : base(message)
        {
            Error = error;
            Id = id;
        }
    }

    public sealed class Request
    {
        public long Id;
        public string Cmd;
        public Hand Hand;
        public int Ms;
        public double Duty;
        public int PeriodMs;
        public long ProtocolVersion;
        public string Client;

        static bool IsInt(object v) { return v is long || v is BigInteger; }
        static bool IntIn(object v, long lo, long hi) { return v is long && (long)v >= lo && (long)v <= hi; }
        static string Show(object v)
        {
            if (v == null) return "null";
            if (v is bool) return (bool)v ? "true" : "false";
            if (v is string) return Json.Quote((string)v);
            if (v is double) { double d = (double)v; return double.IsInfinity(d) ? "inf" : Json.Number(d); }
            if (v is long || v is BigInteger) return v.ToString();
            return v.GetType().Name;
        }

        /// <summary>One line (no LF; a trailing CR is dropped) → a checked request.</summary>
        public static Request Decode(byte[] line)
        {
            string text;
            try
            {
                text = new UTF8Encoding(false, true).GetString(line);
            }
            catch (ArgumentException)
            {
                throw new BadRequest("Hi5 request line is not UTF-8");
            }
            object parsed;
            try
            {
                parsed = Json.Parse(text);
            }
            catch (JsonError e)
            {
                throw new BadRequest("Hi5 request line is not JSON (" + e.Message + ")");
            }
            var obj = parsed as Dictionary<string, object>;
            if (obj == null)
                throw new BadRequest("Hi5 request must be a JSON object, got " + (parsed == null ? "null" : parsed.GetType().Name));
            object idv;
            obj.TryGetValue("id", out idv);
            if (!IntIn(idv, 0, Protocol.MaxId))
                throw new BadRequest("request id must be an integer in [0, " + Protocol.MaxId + "], got " + Show(idv));
            long id = (long)idv;
            object cmdv;
            obj.TryGetValue("cmd", out cmdv);
            var cmd = cmdv as string;
            if (cmd == null)
                throw new BadRequest("request needs a string 'cmd', got " + Show(cmdv), "bad_request", id);
            if (Array.IndexOf(Protocol.Commands, cmd) < 0)
                throw new BadRequest("unknown cmd " + Json.Quote(cmd) + "; known: hello, vibrate, duty, stop",
                                     "unknown_command", id);
            var r = new Request { Id = id, Cmd = cmd };
            if (cmd == "hello")
            {
                object p, c;
                if (!obj.TryGetValue("protocol", out p)) p = (long)Protocol.Version;
                if (!obj.TryGetValue("client", out c)) c = "";
                if (!IsInt(p) || !(c is string))
                    throw new BadRequest("hello 'protocol' must be an integer and 'client' a string", "bad_request", id);
                r.ProtocolVersion = p is long ? (long)p : long.MaxValue;
                r.Client = (string)c;
                return r;
            }
            object handv;
            if (!obj.TryGetValue("hand", out handv))
                throw new BadRequest(cmd + " needs 'hand' ('left' or 'right')", "bad_request", id);
            if (!(handv is string) || ((string)handv != "left" && (string)handv != "right"))
                throw new BadRequest(cmd + " 'hand' must be 'left' or 'right', got " + Show(handv), "bad_value", id);
            r.Hand = (string)handv == "left" ? Hand.Left : Hand.Right;
            if (cmd == "vibrate")
            {
                object ms;
                if (!obj.TryGetValue("ms", out ms))
                    throw new BadRequest("vibrate needs 'ms' (an integer in [1, 10000])", "bad_request", id);
                if (!IntIn(ms, 1, Protocol.MaxVibrateMs))
                    throw new BadRequest("vibrate 'ms' must be an integer in [1, 10000], got " + Show(ms), "bad_value", id);
                r.Ms = (int)(long)ms;
            }
            else if (cmd == "duty")
            {
                object duty, period;
                if (!obj.TryGetValue("duty", out duty))
                    throw new BadRequest("duty needs 'duty' (a number in [0, 1])", "bad_request", id);
                double dv;
                if (duty is long) dv = (long)duty;
                else if (duty is double) dv = (double)duty;
                else if (duty is BigInteger) dv = double.PositiveInfinity;
                else dv = double.NaN;
                if (!(dv >= 0.0 && dv <= 1.0)) // NaN (not a number at all) fails too
                    throw new BadRequest("duty 'duty' must be a number in [0, 1], got " + Show(duty), "bad_value", id);
                if (!obj.TryGetValue("period_ms", out period)) period = 1000L;
                if (!IntIn(period, Protocol.MinPeriodMs, Protocol.MaxPeriodMs))
                    throw new BadRequest("duty 'period_ms' must be an integer in [1000, 10000], got " + Show(period),
                                         "bad_value", id);
                r.Duty = dv;
                r.PeriodMs = (int)(long)period;
            }
            return r;
        }
    }

    /// <summary>Splits a byte stream into lines of at most MaxLineBytes (LF included), as the
    /// reference LineDecoder does: an over-long line is reported once and skipped up to its LF;
    /// blank lines are skipped; a CR before the LF is dropped.</summary>
    public sealed class LineSplitter
    {
        readonly List<byte> buf = new List<byte>();
        bool skipping;
        public readonly int MaxLine;

        public LineSplitter(int maxLine = Protocol.MaxLineBytes) { MaxLine = maxLine; }

        public void Feed(byte[] data, int n) { for (int k = 0; k < n; k++) buf.Add(data[k]); }

        public void Reset() { buf.Clear(); skipping = false; }

        /// <summary>The next line (null: none complete yet); throws BadRequest for an over-long one.</summary>
        public byte[] Next()
        {
            while (true)
            {
                int i = buf.IndexOf((byte)'\n');
                if (skipping)
                {
                    if (i < 0) { buf.Clear(); return null; }
                    buf.RemoveRange(0, i + 1);
                    skipping = false;
                    continue;
                }
                if (i < 0)
                {
                    if (buf.Count >= MaxLine)
                    {
                        int n = buf.Count;
                        buf.Clear();
                        skipping = true;
                        throw new BadRequest("Hi5 line longer than " + MaxLine + " bytes (no LF in " + n
                                             + " bytes); skipping to the next line");
                    }
                    return null;
                }
                if (i + 1 > MaxLine)
                {
                    buf.RemoveRange(0, i + 1);
                    throw new BadRequest("Hi5 line of " + (i + 1) + " bytes exceeds " + MaxLine + "; skipped it");
                }
                int end = i;
                while (end > 0 && buf[end - 1] == (byte)'\r') end--;
                byte[] line = buf.GetRange(0, end).ToArray();
                buf.RemoveRange(0, i + 1);
                bool blank = true;
                foreach (byte b in line)
                    if (b != ' ' && b != '\t' && b != '\r' && b != '\n' && b != 0x0b && b != 0x0c) { blank = false; break; }
                if (!blank) return line;
            }
        }
    }
}
