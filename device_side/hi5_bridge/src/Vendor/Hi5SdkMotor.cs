// Hi5 bridge: the vendor binding, the only file that names the Noitom SDK. Compiled only
// with -define:HI5_SDK, against the vendor's assembly on the lab PC, or against
// stub/Hi5SdkStub.cs in CI (which checks this file compiles against the signatures below).
//
// [verify] every name here against the Hi5 SDK the lab installs (Noitom Hi5 Unity SDK):
//   - namespace HI5, static class HI5_Manager                                    [verify]
//   - HI5_Manager.EnableLeftVibration(int ms) / EnableRightVibration(int ms)     [verify]
//     (the calls named in protocols §8; the argument type int and unit ms)       [verify]
//   - that ms = 0 stops a running vibration                                      [verify]
//   - HI5_Manager.IsLeftGloveConnected() / IsRightGloveConnected() (bool)        [verify]
//   - HI5_Manager.GetDeviceSerial() (string) and GetFirmwareVersion() (string)   [verify]
//   - which exceptions a failed call throws (anything thrown is sdk_error here)  [verify]
//   - whether the SDK must be called from the Unity main thread; if so, host the
//     bridge in a MonoBehaviour and call Bridge.Handle from Update()              [verify]
#if HI5_SDK
using System;

namespace Semgpbd.Hi5Bridge
{
    public sealed class Hi5SdkMotor : IHi5Motor
    {
        public string Model { get { return "Noitom Hi5"; } }
        public string Firmware { get { return Guard(() => HI5.HI5_Manager.GetFirmwareVersion()) ?? ""; } }
        public string Serial { get { return Guard(() => HI5.HI5_Manager.GetDeviceSerial()) ?? ""; } }

        static string Guard(Func<string> f)
        {
            try { return f(); } catch (Exception) { return null; }
        }

        public bool IsConnected(Hand hand)
        {
            try
            {
                return hand == Hand.Left ? HI5.HI5_Manager.IsLeftGloveConnected() : HI5.HI5_Manager.IsRightGloveConnected();
            }
            catch (Exception)
            {
                return false;
            }
        }

        public void EnableVibration(Hand hand, int ms)
        {
            try
            {
                if (hand == Hand.Left) HI5.HI5_Manager.EnableLeftVibration(ms);
                else HI5.HI5_Manager.EnableRightVibration(ms);
            }
            catch (Exception e)
            {
                throw new SdkError("Hi5 SDK: " + e.GetType().Name + ": " + e.Message);
            }
        }
    }
}
#endif
