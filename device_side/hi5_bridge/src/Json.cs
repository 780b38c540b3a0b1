// Hi5 bridge: a small strict JSON reader and writer (the bridge protocol's one-object lines).
//
// Written out rather than taken from a library because the bridge must run on a bare .NET
// Framework / Mono / Unity runtime (no System.Text.Json, no Newtonsoft) and must tell apart
// what the protocol tells apart: integers from numbers with a fraction or exponent, booleans
// from numbers, and NaN/Infinity (not JSON) from numbers. Duplicate keys: the last one wins
// (as Python's json module, the reference decoder, does).
using System;
using System.Collections.Generic;
using System.Globalization;
using System.Text;

namespace Semgpbd.Hi5Bridge
{
    public sealed class JsonError : Exception
    {
        public JsonError(string message) : base(message) { }
    }

    /// <summary>An integer that did not fit a long: kept as text, still an integer.</summary>
    public sealed class BigInteger
    {
        public readonly string Digits;
        public BigInteger(string digits) { Digits = digits; }
        public override string ToString() { return Digits; }
    }

    public static class Json
    {
        const int MaxDepth = 64;

        /// <summary>Parse one JSON value: Dictionary&lt;string, object&gt;, List&lt;object&gt;,
        /// string, long, BigInteger, double, bool or null.</summary>
        public static object Parse(string text)
        {
            int i = 0;
            SkipWs(text, ref i);
            object v = Value(text, ref i, 0);
            SkipWs(text, ref i);
            if (i != text.Length)
                throw new JsonError("extra data at char " + i);
            return v;
        }

        static void SkipWs(string s, ref int i)
        {
            while (i < s.Length && (s[i] == ' ' || s[i] == '\t' || s[i] == '\n' || s[i] == '\r')) i++;
        }

        static object Value(string s, ref int i, int depth)
        {
            if (depth > MaxDepth) throw new JsonError("nesting deeper than " + MaxDepth);
            if (i >= s.Length) throw new JsonError("expecting a value at char " + i);
            char c = s[i];
            if (c == '{') return Obj(s, ref i, depth);
            if (c == '[') return Arr(s, ref i, depth);
            if (c == '"') return Str(s, ref i);
            if (c == '-' || (c >= '0' && c <= '9')) return Num(s, ref i);
            if (Lit(s, ref i, "true")) return true;
            if (Lit(s, ref i, "false")) return false;
            if (Lit(s, ref i, "null")) return null;
            throw new JsonError("expecting a value at char " + i);
        }

        static bool Lit(string s, ref int i, string word)
        {
            if (string.CompareOrdinal(s, i, word, 0, word.Length) == 0) { i += word.Length; return true; }
            return false;
        }

        static Dictionary<string, object> Obj(string s, ref int i, int depth)
        {
            var d = new Dictionary<string, object>();
            i++; // {
            SkipWs(s, ref i);
            if (i < s.Length && s[i] == '}') { i++; return d; }
            while (true)
            {
                SkipWs(s, ref i);
                if (i >= s.Length || s[i] != '"') throw new JsonError("expecting a property name at char " + i);
                string key = Str(s, ref i);
                SkipWs(s, ref i);
                if (i >= s.Length || s[i] != ':') throw new JsonError("expecting ':' at char " + i);
                i++;
                SkipWs(s, ref i);
                d[key] = Value(s, ref i, depth + 1);
                SkipWs(s, ref i);
                if (i < s.Length && s[i] == ',') { i++; continue; }
                if (i < s.Length && s[i] == '}') { i++; return d; }
                throw new JsonError("expecting ',' or '}' at char " + i);
            }
        }

        static List<object> Arr(string s, ref int i, int depth)
        {
            var a = new List<object>();
            i++; // [
            SkipWs(s, ref i);
            if (i < s.Length && s[i] == ']') { i++; return a; }
            while (true)
            {
                SkipWs(s, ref i);
                a.Add(Value(s, ref i, depth + 1));
                SkipWs(s, ref i);
                if (i < s.Length && s[i] == ',') { i++; continue; }
                if (i < s.Length && s[i] == ']') { i++; return a; }
                throw new JsonError("expecting ',' or ']' at char " + i);
            }
        }

        static string Str(string s, ref int i)
        {
            var sb = new StringBuilder();
            i++; // "
            while (true)
            {
                if (i >= s.Length) throw new JsonError("unterminated string");
                char c = s[i++];
                if (c == '"') return sb.ToString();
                if (c < 0x20) throw new JsonError("control character in a string at char " + (i - 1));
                if (c != '\\') { sb.Append(c); continue; }
                if (i >= s.Length) throw new JsonError("unterminated escape");
                char e = s[i++];
                switch (e)
                {
                    case '"': sb.Append('"'); break;
                    case '\\': sb.Append('\\'); break;
                    case '/': sb.Append('/'); break;
                    case 'b': sb.Append('\b'); break;
                    case 'f': sb.Append('\f'); break;
                    case 'n': sb.Append('\n'); break;
                    case 'r': sb.Append('\r'); break;
                    case 't': sb.Append('\t'); break;
                    case 'u':
                        if (i + 4 > s.Length) throw new JsonError("bad \\u escape");
                        int code;
                        if (!int.TryParse(s.Substring(i, 4), NumberStyles.AllowHexSpecifier, CultureInfo.InvariantCulture, out code))
                            throw new JsonError("bad \\u escape");
                        sb.Append((char)code);
                        i += 4;
                        break;
                    default: throw new JsonError("bad escape \\" + e);
                }
            }
        }

        static object Num(string s, ref int i)
        {
            int start = i;
            bool isFloat = false;
            if (s[i] == '-') i++;
            if (i >= s.Length) throw new JsonError("expecting a value at char " + start);
            if (s[i] == '0') i++;
            else if (s[i] >= '1' && s[i] <= '9') { while (i < s.Length && char.IsDigit(s[i]) && s[i] < 128) i++; }
            else throw new JsonError("expecting a value at char " + start);
            if (i < s.Length && s[i] == '.')
            {
                int f = ++i;
                while (i < s.Length && s[i] >= '0' && s[i] <= '9') i++;
                if (i == f) throw new JsonError("bad number at char " + start);
                isFloat = true;
            }
            if (i < s.Length && (s[i] == 'e' || s[i] == 'E'))
            {
                i++;
                if (i < s.Length && (s[i] == '+' || s[i] == '-')) i++;
                int f = i;
                while (i < s.Length && s[i] >= '0' && s[i] <= '9') i++;
                if (i == f) throw new JsonError("bad number at char " + start);
                isFloat = true;
            }
            string text = s.Substring(start, i - start);
            if (isFloat)
            {
                double d;
                try
                {
                    d = double.Parse(text, NumberStyles.Float, CultureInfo.InvariantCulture);
                }
                catch (OverflowException) // .NET Framework / Mono throw where Python gives inf
                {
                    d = text[0] == '-' ? double.NegativeInfinity : double.PositiveInfinity;
                }
                return d; // +-Infinity passes no range check
            }
            long v;
            if (long.TryParse(text, NumberStyles.AllowLeadingSign, CultureInfo.InvariantCulture, out v)) return v;
            return new BigInteger(text);
        }

        // -- writing ---------------------------------------------------------------------
        public static string Quote(string s)
        {
            var sb = new StringBuilder("\"");
            foreach (char c in s)
            {
                switch (c)
                {
                    case '"': sb.Append("\\\""); break;
                    case '\\': sb.Append("\\\\"); break;
                    case '\n': sb.Append("\\n"); break;
                    case '\r': sb.Append("\\r"); break;
                    case '\t': sb.Append("\\t"); break;
                    case '\b': sb.Append("\\b"); break;
                    case '\f': sb.Append("\\f"); break;
                    default:
                        if (c < 0x20 || c > 0x7e) sb.Append("\\u").Append(((int)c).ToString("x4"));
                        else sb.Append(c);
                        break;
                }
            }
            return sb.Append('"').ToString();
        }

        /// <summary>A double as Python's json writes it: shortest round-trip digits, and an
        /// integral value with ".0" (1.0, not 1).</summary>
        public static string Number(double d)
        {
            if (double.IsNaN(d) || double.IsInfinity(d)) throw new ArgumentException("not a JSON number");
            string r = d.ToString("R", CultureInfo.InvariantCulture);
            if (r.IndexOf('.') < 0 && r.IndexOf('E') < 0) r += ".0";
            return r;
        }
    }
}
