// Hi5 bridge: the motor behind a small interface, and the simulated one used in tests.
using System;
using System.Collections.Generic;

namespace Semgpbd.Hi5Bridge
{
    /// <summary>Raised by a motor when the vendor call failed (the reply is sdk_error).</summary>
    public sealed class SdkError : Exception
    {
        public SdkError(string message) : base(message) { }
    }

    /// <summary>What the bridge needs from the glove's vibration motor.</summary>
    public interface IHi5Motor
    {
        string Model { get; }
        string Firmware { get; }
        string Serial { get; }
        /// <summary>The glove for that hand is paired and its dongle present.</summary>
        bool IsConnected(Hand hand);
        /// <summary>Enable&lt;Hand&gt;Vibration(ms); ms 0 stops a running vibration. Throws SdkError.</summary>
        void EnableVibration(Hand hand, int ms);
    }

    /// <summary>A motor that only records: every call is reported to <c>OnCall</c> (the
    /// program prints it as an "SDK" trace line). <c>FailNext</c> makes the next calls for
    /// a hand fail, to test sdk_error.</summary>
    public sealed class SimulatedMotor : IHi5Motor
    {
        readonly HashSet<Hand> hands;
        readonly Dictionary<Hand, int> failures = new Dictionary<Hand, int>();
        public Action<Hand, int> OnCall = delegate { };

        public SimulatedMotor(IEnumerable<Hand> connected, string model, string firmware, string serial)
        {
            hands = new HashSet<Hand>(connected);
            Model = model;
            Firmware = firmware;
            Serial = serial;
        }

        public string Model { get; private set; }
        public string Firmware { get; private set; }
        public string Serial { get; private set; }

        public bool IsConnected(Hand hand) { return hands.Contains(hand); }

        public void FailNext(Hand hand, int count)
        {
            lock (failures) failures[hand] = count;
        }

        public void EnableVibration(Hand hand, int ms)
        {
            lock (failures)
            {
                int left;
                if (failures.TryGetValue(hand, out left) && left > 0)
                {
                    failures[hand] = left - 1;
                    throw new SdkError("simulated SDK failure on the " + Protocol.HandName(hand) + " glove");
                }
            }
            OnCall(hand, ms);
        }
    }
}
